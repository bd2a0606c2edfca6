"""The HTTP API: an app factory and one router per resource. Routers only adapt HTTP to the handlers."""

from service.api.app import create_app

__all__ = ["create_app"]
