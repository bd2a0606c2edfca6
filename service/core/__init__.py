"""The service's use cases, once: every adapter (HTTP, Zenoh, ingest streams, the CLI) calls these.

Layers inside, from the top: :mod:`.service` (the composition root, :func:`build_service`) -> one module per
resource (:mod:`.plans`, :mod:`.classifications`, :mod:`.kernel_sets`, :mod:`.datasets`, :mod:`.builds`,
:mod:`.jobs`, :mod:`.ingest`) -> shared pieces (:mod:`.wire`, :mod:`.models`, :mod:`.events`, :mod:`.lane`,
:mod:`.status`) -> :mod:`.errors`. The core imports no adapter (``service.api``, ``service.zenoh``,
``service.cli``); docs/ARCHITECTURE.md draws the whole graph.
"""
