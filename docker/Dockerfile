# fpca-kernels: the CLI (and, later, the service) in a slim Python image.
# Build from the repository root:  docker build -f docker/Dockerfile -t fpca-kernels .
# Run the demo on data mounted from the host:
#   docker run --rm -v /path/to/data:/data -e FPCA_DATA=/data -v "$PWD/out:/app/out" fpca-kernels fpca demo
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    OPENBLAS_NUM_THREADS=1 \
    PIP_NO_CACHE_DIR=1

WORKDIR /app
COPY pyproject.toml README.md ./
COPY fpca ./fpca
COPY service ./service
COPY clients ./clients
RUN pip install --upgrade pip && pip install '.[peers]'
# Compile the planner's numba kernel now (cached in the image) instead of on the first plan.
RUN python -c "from fpca.planning.active_set import compile_kernel; compile_kernel()"

# Without mounted data, `fpca demo` downloads the public datasets (checksummed) into this cache.
ENV XDG_CACHE_HOME=/cache
VOLUME ["/cache", "/app/out"]
CMD ["fpca", "demo"]
