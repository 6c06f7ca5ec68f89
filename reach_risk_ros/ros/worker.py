"""A node's compute thread: batches from an :class:`~reach_risk_ros.core.sfrs.inbox.Inbox`.

The executor's callbacks stay short (convert, put into the inbox); :class:`InboxWorker` runs
``process(batch)`` on its own thread for everything that came since the previous batch. It never
dies silently: an unexpected error is logged with its traceback, kept in ``fatal_error`` and
shuts the node's context down, so that ``rclpy.spin`` returns and
:func:`reach_risk_ros.ros.node_main.run_node` exits with code 1 (the launcher restarts the node).
"""

from __future__ import annotations

import threading
import traceback
from collections.abc import Callable

from rclpy.node import Node

from reach_risk_ros.core.sfrs.inbox import Batch, Inbox


class InboxWorker:
    """Starts at construction; :meth:`stop` closes the inbox and joins the thread."""

    def __init__(self, node: Node, inbox: Inbox, process: Callable[[Batch], None],
                 name: str, prepare: Callable[[], None] | None = None) -> None:
        self._node = node
        self._inbox = inbox
        self._process = process
        #: run first on the thread (its per-thread buffers), before it takes any input
        self._prepare = prepare
        #: the error that stopped the thread (None while it runs or after a clean stop)
        self.fatal_error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            if self._prepare is not None:
                self._prepare()
        except Exception as err:
            self._fail(err)
            return
        while (batch := self._inbox.take()) is not None:
            try:
                self._process(batch)
            except Exception as err:
                if not self._node.context.ok():
                    return  # shutting down: a publish on a finalised publisher
                self._fail(err)
                return

    def _fail(self, err: Exception) -> None:
        """Keep ``err``, log it with its traceback, shut the node's context down."""
        self.fatal_error = err
        self._node.get_logger().fatal(
            f"{self._thread.name} stopped on an unexpected error, the node stops:\n"
            + traceback.format_exc())
        self._node.context.try_shutdown()

    def stop(self, timeout_s: float = 5.0) -> None:
        """Let the thread finish its batch and end (the inbox takes nothing more)."""
        self._inbox.close()
        self._thread.join(timeout=timeout_s)
