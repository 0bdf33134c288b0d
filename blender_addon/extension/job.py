"""One sun estimate as a plain state machine that the modal operator steps from its timer (and that tests step
the same way through bpy in background mode).

States: ``reading`` (one clip frame per :meth:`EstimateJob.step`, on the main thread, because reading a
frame goes through bpy) -> ``estimating`` (a worker thread runs the pure estimator; each step drains its
queue) -> ``done``, ``failed`` or ``cancelled``. :attr:`progress` runs from 0 to 1 over both phases, and
:meth:`cancel` stops either phase at the next step. The worker never touches bpy data.
"""

import queue
import threading

import bpy
import numpy as np

from . import frames, prefs
from .estimator.core.e2e import load_e2e_model
from .estimator.core.errors import SunlitError
from .estimator.core.fusion import plan_method, run_estimate
from .estimator.core.geometry import level_from_cameras
from .estimator.core.horizon import world_is_unoriented
from .estimator.core.inference import OnnxSunNet, card_work_width, model_method

READ_SHARE = 0.5  # of the progress bar, for reading the frames


class Cancelled(Exception):
    pass


def load_model(context, props):
    """(network, fused?, model): the panel's method, ``auto`` resolved from the model file or the shipped cards."""
    p = prefs.get(context)
    path = bpy.path.abspath(p.model_path) if p and p.model_path else None
    threads = p.threads if p else 0
    network, fused = plan_method(props.method, model_method(path) if path else None)
    if network == "e2e":
        return network, fused, load_e2e_model(path, threads)
    return network, fused, OnnxSunNet(path, threads=threads)


class EstimateJob:
    def __init__(self, context, props):
        """Resolve the model, the clip, the sampled frame numbers, their poses and the field of view (fast, main
        thread); raises SunlitError for anything the user must fix first."""
        self.props = props
        self.plan = load_model(context, props)
        self.work_width = card_work_width(self.plan[2])
        self.clip = frames.resolve_clip(context, props.clip_name)
        self.frame_numbers = frames.sample_frame_numbers(self.clip, props.frame_count, props.frame_start,
                                                         props.frame_end)
        self.poses, self.static, self.pose_source = frames.frame_poses(context, self.clip, self.frame_numbers)
        self.pose_warnings: list = []
        self.R_level = None  # R_level_from_scene where the poses' world is not oriented (no floor set)
        self._orientation_pending = False
        if not self.static:
            verdict, self._orientation_why = world_is_unoriented(self.poses)
            if verdict:
                self._level()
            self._orientation_pending = verdict is None  # the sky in the frames decides
        self.hfov = frames.clip_hfov_deg(self.clip, context.scene)
        if props.use_place_time and not props.time_text:  # fill place and time from the file, where it has them
            frames.fill_place_time(self.clip, props)
        self.images: list = []
        self.state = "reading"
        self.result = None
        self.error = ""
        self._estimate_progress = 0.0
        self._queue: queue.Queue = queue.Queue()
        self._cancel = threading.Event()
        self._thread = None

    # -- what the operator reads ------------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        return self.state in ("done", "failed", "cancelled")

    @property
    def progress(self) -> float:
        if self.state == "done":
            return 1.0
        read = len(self.images) / max(len(self.frame_numbers), 1)
        return READ_SHARE * read + (1 - READ_SHARE) * self._estimate_progress

    def cancel(self) -> None:
        self._cancel.set()

    @property
    def cancel_event(self) -> threading.Event:
        return self._cancel

    # -- the work ---------------------------------------------------------------------------------------
    def step(self) -> bool:
        """Do one bounded piece of work; returns :attr:`finished`."""
        if self.finished:
            return True
        if self._cancel.is_set() and self.state == "reading":
            self.state = "cancelled"
            return True
        if self.state == "reading":
            try:
                f = self.frame_numbers[len(self.images)]
                self.images.append(frames.read_frame(self.clip, f, self.work_width))
            except SunlitError as exc:
                self.state, self.error = "failed", str(exc)
                return True
            if len(self.images) == len(self.frame_numbers):
                self._start_worker()
            return False
        while True:
            try:
                kind, payload = self._queue.get_nowait()
            except queue.Empty:
                return False
            if kind == "progress":
                self._estimate_progress = payload
            elif kind == "done":
                self.state, self.result = "done", self._in_scene_frame(payload)
                return True
            elif kind == "cancelled":
                self.state = "cancelled"
                return True
            else:
                self.state, self.error = "failed", payload
                return True

    def _in_scene_frame(self, result):
        """The result with its pose source and, for leveled poses, its sun turned back into the scene's frame
        (the elevation and azimuth stay those about the footage's own up)."""
        result.pose_source, result.pose_warnings = self.pose_source, list(self.pose_warnings)
        if self.R_level is not None:
            back = self.R_level.T
            result.sun_world = back @ np.asarray(result.sun_world)
            result.up_world = back @ np.array([0.0, 0.0, 1.0])
            for c in getattr(result, "cues", None) or []:
                if c.sun_world is not None:
                    c.sun_world = back @ np.asarray(c.sun_world)
        return result

    def _footage(self):
        names = [frames.frame_name(self.clip, f) for f in self.frame_numbers]
        return frames.ClipFootage(self.images, names, self.poses, [self.hfov] * len(self.images), self.static,
                                  self.frame_numbers)

    def _level(self) -> None:
        """Take the average camera as level (the world is not oriented) and say so."""
        self.R_level, _ = level_from_cameras(self.poses, max_tilt_deg=-1.0)
        self.poses = [self.R_level @ R for R in self.poses]
        self.pose_source += "; not oriented, leveled from the footage"
        self.pose_warnings.append(
            f"the solve is not oriented ({self._orientation_why}): the average camera is taken as level and the "
            f"sun expressed in the solve's frame; Set Floor (Movie Clip Editor > Solve > Orientation) makes it exact")

    def _refine_vertical(self) -> None:
        """For leveled poses, the sky in the frames read so far tilts the assumed vertical where it would fall
        below the horizon (estimator.core.horizon)."""
        from .estimator.core.horizon import leveling_rotation, refine_vertical, sky_directions

        hfovs = [self.hfov] * len(self.images)
        up, info = refine_vertical(sky_directions(self.images, self.poses, hfovs), np.array([0.0, 0.0, 1.0]))
        if info["tilt_deg"] > 0:
            Q = leveling_rotation(up)
            self.poses = [Q @ R for R in self.poses]
            self.R_level = Q @ self.R_level
            self.pose_source += f" (vertical tilted {info['tilt_deg']:.0f}° to keep the sky above the horizon)"

    def _start_worker(self) -> None:
        if self._orientation_pending:
            verdict, self._orientation_why = world_is_unoriented(self.poses, self.images,
                                                                 [self.hfov] * len(self.images))
            if verdict:
                self._level()
        if self.R_level is not None:
            self._refine_vertical()
        footage = self._footage()
        network, fused, model = self.plan
        seed, crops = self.props.seed, self.props.crops

        def progress(done, total):
            if self._cancel.is_set():
                raise Cancelled()
            self._queue.put(("progress", done / total))

        def work():
            try:
                self._queue.put(("done", run_estimate(footage, network, model, fused, seed, crops, progress)))
            except Cancelled:
                self._queue.put(("cancelled", None))
            except SunlitError as exc:
                self._queue.put(("error", str(exc)))
            except Exception as exc:  # reported on the main thread
                self._queue.put(("error", f"{type(exc).__name__}: {exc}"))

        self.state = "estimating"
        self._thread = threading.Thread(target=work, daemon=True)
        self._thread.start()

    def run(self, wait_s: float = 0.005) -> "EstimateJob":
        """Step to the end (scripts): the same path as the modal operator, without the UI."""
        import time

        while not self.step():
            if self.state == "estimating":
                time.sleep(wait_s)
        return self
