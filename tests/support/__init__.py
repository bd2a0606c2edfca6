"""What the tests share that is not a fixture: where things are (``paths``), a real ``fpca serve`` process
(``service_process``), replicas behind a Zenoh router (``zenoh_cluster``), a hand-driven ingest publisher
(``ingest_rig``), a viewer-side ``rerun`` process (``live_viewer``), plan requests and byte mutations the tests
send (``requests``, ``mutations``), and the schemathesis hooks and configuration."""
