"""Does the official MetaWear SDK accept our emulated MetaMotionR? Prints one JSON line.

Fetches the ``metawear`` 1.0.8 source distribution from PyPI (with pip), builds its C++
SDK with the system's g++ and make, loads it with the SDK's own ctypes bindings, and
puts :class:`~laserturret.sim.metawear_board.MetaMotionR` behind the four GATT
callbacks the SDK asks for (write, read, enable notifications, on disconnect). Then it
runs ``mbl_mw_metawearboard_initialize`` and reports its status (0 = the SDK took the
board as a MetaMotion R), the model the SDK saw, and every command the emulator did not
know. Everything is fetched and built outside the repository (``--work``, default
``/tmp/laserturret-metawear-sdk``); nothing of the SDK is committed.

    .venv/bin/python scripts/check_metawear_sdk.py
"""

from __future__ import annotations

import argparse
import asyncio
import ctypes
import importlib.util
import json
import subprocess
import sys
import tarfile
import threading
import time
import uuid
from collections.abc import Callable, Coroutine
from pathlib import Path
from types import ModuleType
from typing import Any

from laserturret.sim.metawear_board import MetaMotionR, ScriptedMotion

VERSION = "1.0.8"
DEFAULT_WORK = Path("/tmp/laserturret-metawear-sdk")
#: The SDK's own initialise timeout is a few seconds; wait a little longer for it.
INIT_WAIT_S = 60.0
#: Build flags: the Makefile's, minus -Werror (newer g++ warns where 2019's did not).
CXXFLAGS = ("-std=c++11 -fPIC -fvisibility=hidden -fvisibility-inlines-hidden -w -Isrc "
            "-DMETAWEAR_DLL -DMETAWEAR_DLL_EXPORTS -O1")


def build(work: Path) -> tuple[Path, Path]:
    """The built ``libmetawear.so`` and the SDK's ``cbindings.py`` (fetched if needed)."""
    work.mkdir(parents=True, exist_ok=True)
    sdist = work / f"metawear-{VERSION}.tar.gz"
    if not sdist.exists():
        subprocess.run([sys.executable, "-m", "pip", "download", "-q", "--no-deps",
                        "--no-binary", ":all:", f"metawear=={VERSION}", "-d", str(work)],
                       check=True)
    sdk = work / f"metawear-{VERSION}" / "MetaWear-SDK-Cpp"
    if not sdk.exists():
        with tarfile.open(sdist) as tar:
            tar.extractall(work, filter="data")
    libs = sorted(sdk.glob("dist/release/lib/*/libmetawear.so*"))
    if not libs:
        subprocess.run(["make", "-j2", "build", f"CXXFLAGS={CXXFLAGS}"], cwd=sdk, check=True,
                       stdout=subprocess.DEVNULL)
        libs = sorted(sdk.glob("dist/release/lib/*/libmetawear.so*"))
    bindings = sdk / "bindings" / "python" / "mbientlab" / "metawear" / "cbindings.py"
    return libs[0], bindings


def load_bindings(path: Path) -> ModuleType:
    """The SDK's ctypes bindings module, loaded from its file."""
    spec = importlib.util.spec_from_file_location("metawear_cbindings", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _uuid(char: Any) -> str:
    return str(uuid.UUID(int=(char.contents.uuid_high << 64) | char.contents.uuid_low))


class Bridge:
    """The emulator on its own event loop, behind the SDK's four GATT callbacks.

    Every SDK callback only copies its arguments and queues the work on the loop, where
    one consumer runs it in order: the SDK may call from any of its threads, and the
    emulator and the SDK's handlers then both run on the loop thread.
    """

    def __init__(self, cb: ModuleType) -> None:
        self.cb = cb
        self.board = MetaMotionR(ScriptedMotion.still(), realtime=True)
        self.loop = asyncio.new_event_loop()
        self.queue: asyncio.Queue[Callable[[], Coroutine[Any, Any, None]]] | None = None
        self.thread = threading.Thread(target=self._run, name="emulator", daemon=True)
        self.transport: Any = None
        self.disconnect_handler: Any = None
        self.keep: list[Any] = []  # ctypes callbacks and buffers must outlive their use
        self.ready = threading.Event()
        self.stopping = False

    def _run(self) -> None:
        asyncio.set_event_loop(self.loop)
        self.loop.run_until_complete(self._main())

    async def _main(self) -> None:
        self.queue = asyncio.Queue()
        self.transport = self.board.transport_factory(self._lost)
        await self.transport.connect()
        self.ready.set()
        while not self.stopping:
            job = await self.queue.get()
            await job()
        self.disconnect_handler = None
        await self.transport.disconnect()
        await asyncio.sleep(0)  # let the emulator's tasks see the disconnect

    def close(self) -> None:
        """Disconnect the emulator and end the loop thread."""

        async def stop() -> None:
            self.stopping = True

        self.post(stop)
        self.thread.join(10.0)
        self.loop.close()

    def _lost(self) -> None:
        handler = self.disconnect_handler
        if handler is not None:
            handler[0](handler[1], 0)

    def post(self, job: Callable[[], Coroutine[Any, Any, None]]) -> None:
        """Queue ``job`` on the loop (thread-safe)."""
        assert self.queue is not None
        self.loop.call_soon_threadsafe(self.queue.put_nowait, job)

    def call(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` on the loop thread, in the queue's order."""

        async def job() -> None:
            fn()

        self.post(job)

    def connection(self) -> Any:
        """The ``BtleConnection`` whose callbacks reach the emulator."""
        cb = self.cb

        def buffer(data: bytes) -> Any:
            buf = (ctypes.c_ubyte * max(1, len(data))).from_buffer_copy(data or b"\0")
            self.keep.append(buf)
            return buf

        def write(_ctx: Any, _caller: Any, write_type: int, char: Any, value: Any,
                  length: int) -> None:
            data = bytes(value[:length])
            target = _uuid(char)
            response = write_type == cb.GattCharWriteType.WITH_RESPONSE

            async def job() -> None:
                await self.transport.write(target, data, response=response)

            self.post(job)

        def read(_ctx: Any, caller: Any, char: Any, handler: Any) -> None:
            target = _uuid(char)

            async def job() -> None:
                data = await self.transport.read(target)
                handler(caller, buffer(data), len(data))

            self.post(job)

        def notify(_ctx: Any, caller: Any, char: Any, handler: Any, ready: Any) -> None:
            target = _uuid(char)

            def on_data(data: bytes) -> None:
                handler(caller, buffer(data), len(data))

            async def job() -> None:
                await self.transport.start_notify(target, on_data)
                ready(caller, 0)

            self.post(job)

        def on_disconnect(_ctx: Any, caller: Any, handler: Any) -> None:
            self.disconnect_handler = (handler, caller)

        fns = (
            cb.FnVoid_VoidP_VoidP_GattCharWriteType_GattCharP_UByteP_UByte(write),
            cb.FnVoid_VoidP_VoidP_GattCharP_FnIntVoidPtrArray(read),
            cb.FnVoid_VoidP_VoidP_GattCharP_FnIntVoidPtrArray_FnVoidVoidPtrInt(notify),
            cb.FnVoid_VoidP_VoidP_FnVoidVoidPtrInt(on_disconnect),
        )
        self.keep.extend(fns)
        conn = cb.BtleConnection(write_gatt_char=fns[0], read_gatt_char=fns[1],
                                 enable_notifications=fns[2], on_disconnect=fns[3])
        self.keep.append(conn)
        return conn


def check(lib_path: Path, bindings_path: Path) -> dict[str, Any]:
    """Initialise the emulator with the SDK; what came of it."""
    cb = load_bindings(bindings_path)
    lib = ctypes.CDLL(str(lib_path))
    cb.init_libmetawear(lib)
    bridge = Bridge(cb)
    bridge.thread.start()
    if not bridge.ready.wait(10.0):
        raise RuntimeError("the emulator did not come up")
    conn = bridge.connection()
    done = threading.Event()
    result: dict[str, Any] = {}
    holder: dict[str, Any] = {}

    def initialized(_ctx: Any, board: Any, status: int) -> None:
        result["status"] = status
        result["model"] = lib.mbl_mw_metawearboard_get_model_name(board).decode()
        done.set()

    on_init = cb.FnVoid_VoidP_VoidP_Int(initialized)
    t0 = time.monotonic()

    def start() -> None:
        holder["board"] = lib.mbl_mw_metawearboard_create(ctypes.byref(conn))
        lib.mbl_mw_metawearboard_initialize(holder["board"], None, on_init)

    bridge.call(start)
    finished = done.wait(INIT_WAIT_S)
    result["seconds"] = round(time.monotonic() - t0, 3)
    if not finished:
        result["status"] = None
    else:
        bridge.call(lambda: lib.mbl_mw_metawearboard_tear_down(holder["board"]))
        time.sleep(0.5)  # let the tear-down commands reach the emulator
    if "board" in holder:
        bridge.call(lambda: lib.mbl_mw_metawearboard_free(holder["board"]))
    bridge.close()
    result["unknown_commands"] = [w.hex(" ") for w in bridge.board.unknown_writes]
    result["write_rule_violations"] = [w.hex(" ") for w in bridge.board.write_rule_violations]
    result["emulator_commands"] = len(bridge.board.writes)
    result["ok"] = result["status"] == 0 and not result["unknown_commands"]
    return result


def main() -> int:
    """Fetch, build, check; one JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=DEFAULT_WORK,
                        help=f"where the SDK is fetched and built (default {DEFAULT_WORK})")
    args = parser.parse_args()
    lib, bindings = build(args.work)
    report = {"sdk": f"metawear {VERSION}", "library": str(lib), **check(lib, bindings)}
    print(json.dumps(report))
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
