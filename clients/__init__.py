"""Typed Python clients of the fpca service: :class:`FpcaClient` (HTTP) and :class:`FpcaZenohClient` (Zenoh).

Both return the wire models of ``service.schemas`` and raise :class:`FpcaApiError` for every failure. This
package imports nothing else from ``service`` (see DESIGN.md).
"""

from clients.errors import FpcaApiError
from clients.http import FpcaClient
from clients.zenoh_client import FpcaZenohClient, Subscription

__all__ = ["FpcaApiError", "FpcaClient", "FpcaZenohClient", "Subscription"]
