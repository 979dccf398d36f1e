"""The ``"dask"`` backend of a sweep: the tasks on an existing Dask cluster (:class:`DaskBackend`).

The same task function and the same batches as on the local pool, so the rows are the same bit
for bit (the ``wall_time`` column aside). The task spec is scattered to every worker once
(:meth:`DaskBackend.share`). Dask distributed is an optional extra (``admittance[distributed]``),
imported when the backend connects, never at this module's import: an address where no Dask
scheduler answers is refused within :data:`CONNECT_TIMEOUT` seconds (:func:`connect`).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, Callable, Sequence

from ..exceptions import InvalidInputError
from .backend import Backend

if TYPE_CHECKING:
    from .options import SweepOptions

__all__ = ["DaskBackend", "connect", "CONNECT_TIMEOUT"]

#: Seconds a connection to a Dask scheduler may take, its first message included.
CONNECT_TIMEOUT = 10.0
#: Largest first message [bytes] a Dask scheduler sends (its handshake: a few hundred bytes); a longer announced
#: length is another protocol's bytes read as one (an SSH banner reads as 2.8 EiB).
_HANDSHAKE_MAX = 1 << 20


def _probe_scheduler(address: str, timeout: float) -> None:
    """Refuse, within ``timeout`` seconds, a ``tcp://`` address where no Dask scheduler answers.

    A Dask scheduler speaks first: on a new connection it sends its handshake, framed by an
    8-byte little-endian length (``distributed.comm.tcp``). A server that sends nothing (an HTTP
    server waits for a request) or a length no handshake has (an SSH banner) is not one: without
    this check the client waits without end for the first, and tries to allocate exabytes for the
    second.
    """
    import socket
    import struct

    text = address.strip()
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    if scheme != "tcp":
        return  # tls, ws, ucx, inproc: left to distributed
    host, _, port_text = rest.rpartition(":")
    host = host.strip("[]")
    try:
        port = int(port_text.split("/")[0])
    except ValueError:
        raise InvalidInputError(f"the scheduler address must be tcp://HOST:PORT; found {address!r}") from None
    if not host or not 0 < port < 65536:
        raise InvalidInputError(f"the scheduler address must be tcp://HOST:PORT; found {address!r}")
    deadline = time.monotonic() + timeout
    where = f"the Dask scheduler at {address}"
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except socket.timeout:
        raise InvalidInputError(f"cannot connect to {where}: no answer within {timeout:g} s") from None
    except OSError as exc:
        raise InvalidInputError(f"cannot connect to {where}: {exc.strerror or exc}") from None
    try:
        data = b""
        while len(data) < 8:
            left = deadline - time.monotonic()
            if left <= 0:
                raise InvalidInputError(
                    f"cannot connect to {where}: a server listens there but sent nothing within {timeout:g} s, as "
                    "a Dask scheduler does at once; is it another service (an HTTP server, the dashboard port "
                    "8787)? The scheduler's address is printed by dask scheduler (default port 8786)")
            sock.settimeout(left)
            try:
                chunk = sock.recv(8 - len(data))
            except socket.timeout:
                continue
            except OSError as exc:
                raise InvalidInputError(f"cannot connect to {where}: {exc.strerror or exc}") from None
            if not chunk:
                raise InvalidInputError(f"cannot connect to {where}: the server closed the connection without the "
                                        "handshake a Dask scheduler sends; is it another service?")
            data += chunk
        (length,) = struct.unpack("<Q", data)
        if not 0 < length <= _HANDSHAKE_MAX:
            shown = data.decode("ascii", "replace")
            raise InvalidInputError(
                f"cannot connect to {where}: the server speaks another protocol (it sent {shown!r}, not a Dask "
                "handshake); give the address of a Dask scheduler (default port 8786)")
    finally:
        sock.close()


def connect(scheduler: Any) -> tuple[Any, bool]:
    """A ``distributed.Client`` for ``scheduler`` (an address or a client) and whether this call opened it.

    Parameters
    ----------
    scheduler
        A ``tcp://host:port`` address (checked first by a probe, within :data:`CONNECT_TIMEOUT`) or a
        ``distributed.Client`` (used as it is, not closed by the sweep).

    Raises
    ------
    InvalidInputError
        Dask distributed is not installed, or no Dask scheduler answers at the address.
    """
    try:
        from distributed import Client
    except ImportError:
        raise InvalidInputError("--scheduler needs Dask distributed: pip install 'admittance[distributed]'") from None
    if isinstance(scheduler, Client):
        return scheduler, False
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise InvalidInputError(f"the scheduler must be an address such as tcp://host:8786; found {scheduler!r}")
    _probe_scheduler(scheduler, CONNECT_TIMEOUT)
    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT), True
    except (OSError, TimeoutError, ValueError, MemoryError) as exc:
        raise InvalidInputError(f"cannot connect to the Dask scheduler at {scheduler}: {' '.join(str(exc).split())}") from None


class DaskBackend(Backend):
    """The tasks of a sweep on the Dask cluster of ``scheduler`` (an address or a ``distributed.Client``).

    Parameters
    ----------
    scheduler
        ``tcp://host:port`` of a running Dask scheduler, or a ``distributed.Client`` (then the
        sweep leaves it open).
    """

    def __init__(self, scheduler: Any) -> None:
        self.scheduler = scheduler
        self.client: Any = None
        self._own = False

    @classmethod
    def from_options(cls, options: SweepOptions) -> DaskBackend:
        """The backend of ``options.scheduler`` (not connected yet).

        Parameters
        ----------
        options
            The sweep's options.
        """
        return cls(options.scheduler)

    def open(self) -> None:
        """Connect to the scheduler (:func:`connect`)."""
        if self.client is None:
            self.client, self._own = connect(self.scheduler)

    def share(self, obj: Any) -> Any:
        """``obj`` scattered to every worker once (a future the tasks take in its place).

        Parameters
        ----------
        obj
            The shared value (the task spec).
        """
        return self.client.scatter(obj, broadcast=True)

    def map(self, fn: Callable[..., Any], argsets: Sequence[tuple[Any, ...]],
            done: Callable[[int, Any], None], *, then: Callable[[], Any] | None = None) -> None:
        """Submit ``fn(*args)`` for every ``args``; call ``done(i, result)`` as each finishes (``then`` is not used).

        Parameters
        ----------
        fn
            A module-level function.
        argsets
            Arguments of each task.
        done
            Called in this process with the task's index and result, in order of completion.
        then
            Ignored: the cluster's workers are not this sweep's to warm up.
        """
        if not argsets:
            return
        from distributed import as_completed

        futures = {self.client.submit(fn, *args, pure=False): i for i, args in enumerate(argsets)}
        try:
            for f in as_completed(list(futures)):
                done(futures[f], f.result())
        except BaseException:  # an interrupt: cancel what is still queued, keep the rows written
            self.client.cancel(list(futures))
            raise

    def close(self, cancel: bool = False) -> None:
        """Close the client if this backend opened it (a client given by the caller stays open).

        Parameters
        ----------
        cancel
            Unused: :meth:`map` has cancelled the queued tasks already.
        """
        client, self.client = self.client, None
        if client is not None and self._own:
            client.close()
