"""Live motion logging: trials streamed over Zenoh (or posted whole over HTTP) are stored, shown live in Rerun
and classified when they end.

A trial streams on ``fpca/v1/ingest/{dataset}/{trial}``:

1. ``{"start": {"dof_names": [...], "units": [...], "frame_rate": 30, "label": ..., "skeleton": <BVH
   HIERARCHY text>, "classify_with": "name@version", "token": ...}}`` (label, skeleton, classify_with
   optional; token when the service has ``FPCA_TOKEN``);
2. frames: JSON ``{"seq": 0, "values": [...]}`` or ``{"seq": 0, "values": [[...], [...]]}`` (``seq`` counts
   frames from 0 and is the first frame's), or binary: Zenoh encoding ``application/octet-stream`` (schema
   ``fpca-frames-v1``), a 24-byte little-endian header ``"FPF1"``, uint32 n_frames, uint32 n_dof, uint32 0,
   uint64 seq, then n_frames x n_dof float64 little-endian, frame after frame
   (:func:`service.schemas.encode_frames`);
3. ``{"end": true}``.

While it streams the publisher holds a liveliness token on the same key. Modules: :mod:`.streams` (the
protocol's state machine), :mod:`.node` (the Zenoh subscriber and its worker), :mod:`.recorder` (the use cases:
store, classify, announce), :mod:`.storage` (SQL), :mod:`.trials` (stored trials as library data and files),
:mod:`.live_view` (Rerun).
"""
