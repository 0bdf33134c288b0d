"""``bpy.ops.sunlit.estimate_sun``: modal with progress and ESC (UI), or blocking (scripts and tests).

The worker thread does numpy and ONNX work only and hands results back through a queue that a timer drains;
it never touches bpy data. Every failure becomes a report and leaves the scene as it was.
"""

import queue
import threading

import bpy
from bpy.props import BoolProperty, StringProperty

from . import apply, frames, prefs
from .estimator.errors import SunlitError
from .estimator.e2e import load_e2e_model
from .estimator.fusion import plan_method, run_estimate
from .estimator.inference import OnnxSunNet

_RUNNING: list = []  # cancel events of running estimates (unregister stops them)


class Cancelled(Exception):
    pass


def cancel_running():
    for ev in list(_RUNNING):
        ev.set()


def _load_model(context, props):
    """(network, fused?, model): the panel's method, ``auto`` resolved from the model file or the shipped cards."""
    p = prefs.get(context)
    path = bpy.path.abspath(p.model_path) if p and p.model_path else None
    threads = p.threads if p else 0
    network, fused = plan_method(props.method, path)
    if network == "e2e":
        return network, fused, load_e2e_model(path, threads)
    return network, fused, OnnxSunNet(path, threads=threads)


def _prepare(context, op):
    props = context.scene.sunlit
    if op.clip:
        props.clip_name = op.clip
    plan = _load_model(context, props)
    footage = frames.gather(context, props, int(plan[2].card.get("work_width", 160)))
    return props, plan, footage


def _estimate(plan, footage, props, progress=None):
    network, fused, model = plan
    return run_estimate(footage, network, model, fused, props.seed, props.crops, progress)


class SUNLIT_OT_estimate_sun(bpy.types.Operator):
    """Estimate the sun direction from the clip's frames and point the scene's Sun lamp along it"""

    bl_idname = "sunlit.estimate_sun"
    bl_label = "Estimate Sun from Footage"
    bl_options = {"REGISTER", "UNDO"}

    blocking: BoolProperty(name="Blocking", default=False, options={"SKIP_SAVE"},
                           description="Run to the end before returning (scripts and tests)")
    clip: StringProperty(name="Clip", default="", options={"SKIP_SAVE"},
                         description="Movie clip name (default: the panel's clip or the scene's active clip)")

    def _fail(self, msg):
        self.report({"ERROR"}, msg)
        return {"CANCELLED"}

    def execute(self, context):
        try:
            props, model, footage = _prepare(context, self)
            result = _estimate(model, footage, props)
            apply.apply_result(context.scene, props, result, footage.static)
        except (SunlitError, ValueError) as exc:
            return self._fail(str(exc))
        except Exception as exc:  # never let a failure escape into Blender
            return self._fail(f"sun estimation failed: {type(exc).__name__}: {exc}")
        self.report({"INFO"}, f"Sun: {props.status}")
        return {"FINISHED"}

    def invoke(self, context, event):
        if self.blocking:
            return self.execute(context)
        try:
            props, model, footage = _prepare(context, self)
        except (SunlitError, ValueError) as exc:
            return self._fail(str(exc))
        except Exception as exc:
            return self._fail(f"sun estimation failed: {type(exc).__name__}: {exc}")
        self._props, self._static = props, footage.static
        self._queue = queue.Queue()
        self._cancel = threading.Event()
        _RUNNING.append(self._cancel)
        n = len(footage.frames)

        def progress(done, total):
            if self._cancel.is_set():
                raise Cancelled()
            self._queue.put(("progress", done / total))

        def work():
            try:
                self._queue.put(("done", _estimate(model, footage, props, progress)))
            except Cancelled:
                self._queue.put(("cancelled", None))
            except Exception as exc:  # reported by the timer on the main thread
                self._queue.put(("error", f"{type(exc).__name__}: {exc}" if not isinstance(exc, SunlitError) else str(exc)))

        self._thread = threading.Thread(target=work, daemon=True)
        self._thread.start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.progress_begin(0, 1)
        props.status = f"estimating from {n} frames... (Esc cancels)"
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _finish(self, context):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        if self._cancel in _RUNNING:
            _RUNNING.remove(self._cancel)

    def modal(self, context, event):
        if event.type == "ESC":
            self._cancel.set()
        if event.type != "TIMER":
            return {"RUNNING_MODAL"} if not self._cancel.is_set() else {"PASS_THROUGH"}
        while True:
            try:
                kind, payload = self._queue.get_nowait()
            except queue.Empty:
                break
            if kind == "progress":
                context.window_manager.progress_update(payload)
            elif kind == "done":
                self._finish(context)
                try:
                    apply.apply_result(context.scene, self._props, payload, self._static)
                except (SunlitError, ValueError) as exc:
                    return self._fail(str(exc))
                self.report({"INFO"}, f"Sun: {self._props.status}")
                return {"FINISHED"}
            elif kind == "cancelled":
                self._finish(context)
                self._props.status = "cancelled; the scene is unchanged"
                self.report({"WARNING"}, "Sun estimation cancelled; the scene is unchanged")
                return {"CANCELLED"}
            else:
                self._finish(context)
                self._props.status = f"failed: {payload}"
                return self._fail(payload)
        return {"RUNNING_MODAL"}
