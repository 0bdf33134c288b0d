"""``bpy.ops.sunlit.estimate_sun``: modal with progress and Esc from the UI, to the end from scripts.

The work is an :class:`~.job.EstimateJob` that the modal operator steps from a timer: frames are read one
per tick on the main thread, then a worker thread runs the pure estimator and never touches bpy data. The UI
keeps taking input meanwhile (every event but the timer and Esc passes through). Scripts get ``execute()``,
which steps the same job to the end. Every failure becomes a report and leaves the scene as it was.
"""

import bpy
from bpy.props import BoolProperty, StringProperty

from . import apply
from .estimator.core.errors import SunlitError
from .job import EstimateJob

_RUNNING: list = []  # running jobs (unregister cancels them)
TIMER_S = 0.05


def cancel_running():
    for job in list(_RUNNING):
        job.cancel()


def _new_job(context, op) -> EstimateJob:
    props = context.scene.sunlit
    if op.clip:
        props.clip_name = op.clip
    return EstimateJob(context, props)


class SUNLIT_OT_estimate_sun(bpy.types.Operator):
    """Estimate the sun direction from the clip's frames and point the scene's Sun lamp along it"""

    bl_idname = "sunlit.estimate_sun"
    bl_label = "Estimate Sun from Footage"
    bl_options = {"REGISTER", "UNDO"}

    # hidden: the redo panel has nothing to tweak, so it never runs an estimate again
    blocking: BoolProperty(name="Blocking", default=False, options={"SKIP_SAVE", "HIDDEN"},
                           description="Run to the end before returning (what scripts get anyway)")
    clip: StringProperty(name="Clip", default="", options={"SKIP_SAVE", "HIDDEN"},
                         description="Movie clip name (default: the panel's clip or the scene's active clip)")

    def _fail(self, msg):
        self.report({"ERROR"}, msg)
        return {"CANCELLED"}

    def _apply(self, context, job):
        if job.state == "cancelled":
            job.props.status = "cancelled; the scene is unchanged"
            self.report({"WARNING"}, "Sun estimation cancelled; the scene is unchanged")
            return {"CANCELLED"}
        if job.state == "failed":
            job.props.status = f"failed: {job.error}"
            return self._fail(job.error)
        try:
            apply.apply_result(context.scene, job.props, job.result, job.static)
        except (SunlitError, ValueError) as exc:
            return self._fail(str(exc))
        self.report({"INFO"}, f"Sun: {job.props.status}")
        return {"FINISHED"}

    def execute(self, context):
        try:
            job = _new_job(context, self)
            _RUNNING.append(job)
            try:
                job.run()
            finally:
                _RUNNING.remove(job)
        except (SunlitError, ValueError) as exc:
            return self._fail(str(exc))
        except Exception as exc:  # never let a failure escape into Blender
            return self._fail(f"sun estimation failed: {type(exc).__name__}: {exc}")
        return self._apply(context, job)

    def invoke(self, context, event):
        if self.blocking:
            return self.execute(context)
        try:
            self._job = _new_job(context, self)
        except (SunlitError, ValueError) as exc:
            return self._fail(str(exc))
        except Exception as exc:
            return self._fail(f"sun estimation failed: {type(exc).__name__}: {exc}")
        _RUNNING.append(self._job)
        wm = context.window_manager
        self._timer = wm.event_timer_add(TIMER_S, window=context.window)
        wm.progress_begin(0, 1)
        self._job.props.status = f"estimating from {len(self._job.frame_numbers)} frames... (Esc cancels)"
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _finish(self, context):
        wm = context.window_manager
        if getattr(self, "_timer", None) is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        if self._job in _RUNNING:
            _RUNNING.remove(self._job)

    def modal(self, context, event):
        if event.type == "ESC":
            self._job.cancel()
            return {"RUNNING_MODAL"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}  # the viewport, the timeline and every other editor keep working
        try:
            done = self._job.step()
        except Exception as exc:  # a bug in a step must not leave the timer behind
            self._finish(context)
            return self._fail(f"sun estimation failed: {type(exc).__name__}: {exc}")
        context.window_manager.progress_update(self._job.progress)
        if not done:
            return {"RUNNING_MODAL"}
        self._finish(context)
        return self._apply(context, self._job)

    def cancel(self, context):
        """Blender ends the modal (a file loads, the window closes): stop the job and remove the timer."""
        self._job.cancel()
        self._finish(context)
