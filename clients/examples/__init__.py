"""Programs to copy: how a robot or a tool uses the service."""
