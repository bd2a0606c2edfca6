"""The service on Zenoh: queryables and publications (:mod:`.node`), live ingest streams (:mod:`.ingest`, with
the stream protocol's state machine in :mod:`.streams`), mirrors (:mod:`.replication`, believing only what the
primary signed: :mod:`.trust`) and a router in one process (:mod:`.router`). Every module here is an adapter over
:mod:`service.core`."""
