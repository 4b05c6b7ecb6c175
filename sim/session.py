"""One simulated participant doing a schedule of trials: the world, the operator, the sensors, the cameras.

Pure and stepped: `step(t_ns)` advances everything to event time `t_ns` and returns the messages the
hardware would produce (arm encoders, PMD and LD6002 bytes, camera frames) plus the task events and, after
each trial, the participant's self-annotations. Inputs arrive through `on_joint_command` (the arm
controller's targets for the simulated arms) and `on_assist_event` / `on_display` (so the operator's
affect feels the assistance). Everything is seeded: the same config and seed give the same bytes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from common import keys
from common.images import encode_face_frame, encode_rgbd
from common.labels import GROUPS, PAIRS, SIDES
from common.messages import AssistEvent, ControlMode, DisplayMessage, JointCommand, Message, SelfAnnotation
from common.time import NS_PER_S
from sim.annotation import annotate, flag_moments
from sim.camera.config import load_camera_config
from sim.camera.rgbd import RgbdCamera
from sim.face_render import render_face, render_no_face
from sim.links import PolarLink, RadarLink
from sim.operator.affect import AffectContext, AffectProcess
from sim.operator.config import OperatorConfig, load_operator_config
from sim.operator.face import FaceDriver
from sim.operator.fatigue import Fatigue
from sim.operator.hands import HandsPlanner, Reach
from sim.operator.holding import hold_point
from sim.operator.physiology import PhysioDrive, PhysioDriver
from sim.operator.traits import OperatorTraits, sample_traits, with_traits
from sim.signals.imu import ForearmTrack, ImuSynth
from sim.signals.ppg import PpgSynth
from sim.signals.radar import RadarSynth
from sim.tasks.config import load_tasks_config
from sim.tasks.objects import TaskObject
from sim.tasks.records import Subgoal, TaskRecord
from sim.tasks.trial import TaskTrial
from sim.world.config import load_world_config
from sim.world.world import World

Output = tuple[str, Message]
ALIGN_GAP_RAD = 0.1  # a master this far from its slave (any joint) is brought to it when the relay waits
MASTER_IDLE_S = 0.3  # no master target for this long: the assist is over, the master returns to teach mode


PPG_RATES_HZ = (55.0, 135.0)
# the faults the simulator injects, by device
FAULTS: dict[str, tuple[str, ...]] = {
    "polar-left": ("disconnect", "flatline", "clipping", "dropout"),
    "polar-right": ("disconnect", "flatline", "clipping", "dropout"),
    "radar": ("silent",),
    "face": ("lost",),
}


@dataclass
class SessionPlan:
    """Who, which group, which trials, and the rates of everything the simulator emits (a rate of 0 switches
    that stream off)."""

    site: str
    participant: str = "p01"
    group: str = "C"
    seed: int = 1
    tasks: tuple[int, ...] = (1, 2, 3)
    trials_per_task: int = 3
    rest_s: float = 5.0
    lead_in_s: float = 1.0  # rest before the first trial (a neutral-state baseline needs a minute of it)
    traits: dict[str, float] = field(default_factory=dict)  # fixed traits instead of the drawn ones (tests, studies)
    signal_hz: float = 10.0
    camera_hz: float = 15.0
    face_hz: float = 10.0
    # half a webcam's 640×480: the face is still ~160 px, far above the estimator's 64 px crops, and a frame
    # renders and encodes in a quarter of the time
    face_size: tuple[int, int] = (320, 240)
    arm_state_hz: float = 100.0
    frames: str = "compressed"  # "raw": uncompressed camera payloads (batch runs on the in-process bus)
    ppg_rate_hz: float = 55.0
    scripted_states: list[tuple[float, float, str]] = field(default_factory=list)  # (from s, to s, state)
    faults: list[tuple[float, float, str, str]] = field(default_factory=list)  # (from s, to s, device, fault)

    def __post_init__(self) -> None:
        if self.group not in GROUPS:
            raise ValueError(f"group must be one of {GROUPS}, got {self.group!r}")
        if not self.tasks or any(t not in (1, 2, 3) for t in self.tasks):
            raise ValueError(f"tasks must be a non-empty list of 1, 2, 3, got {self.tasks}")
        if self.trials_per_task < 1:
            raise ValueError(f"trials_per_task must be >= 1, got {self.trials_per_task}")
        if self.ppg_rate_hz not in PPG_RATES_HZ:
            raise ValueError(
                f"ppg_rate_hz must be one of {PPG_RATES_HZ} (a Verity's PPG rates), got {self.ppg_rate_hz}"
            )
        for start, stop, device, fault in self.faults:
            if fault not in FAULTS.get(device, ()):
                devices = "; ".join(f"{d}: {', '.join(f)}" for d, f in FAULTS.items())
                raise ValueError(f"fault {fault!r} on {device!r} is not one the simulator injects ({devices})")
            if not start < stop:
                raise ValueError(f"fault {fault!r} on {device!r}: from_s {start} must be before to_s {stop}")


class SimSession:
    """Steps one participant's session forward; outputs are (key, message) pairs to publish.

    `operator` replaces the operator model of sim/config/operator.toml (a calibration run tries other values).
    """

    def __init__(self, plan: SessionPlan, t0_ns: int, operator: OperatorConfig | None = None):
        self.plan = plan
        rng = _streams(plan)
        self.rng = rng[0]  # traits, trials, affect, annotations
        self.world = World(load_world_config())
        self.tasks_cfg = load_tasks_config()
        self.op_cfg = operator or load_operator_config()
        self.traits = _draw_traits(self.rng, plan, self.op_cfg)
        self.fatigue = Fatigue(self.traits.fatigability, self.op_cfg.fatigue)
        self.hands = HandsPlanner(self.traits, rng[1], self.op_cfg.hands, self.op_cfg.errors, self.world.kinematics)
        self.physio = PhysioDriver(self.traits, self.op_cfg.physiology, rng[2])
        self.face = FaceDriver(self.traits, self.op_cfg.face, rng[3])
        self.camera = RgbdCamera(load_camera_config(), self.world.base_poses())
        self.ppg = {s: PpgSynth(plan.ppg_rate_hz, rng[4 + i], t0_ns=t0_ns) for i, s in enumerate(SIDES)}
        self.imu = {s: ImuSynth(rng[6 + i], t0_ns=t0_ns) for i, s in enumerate(SIDES)}
        self.radar = RadarSynth(rng[8], t0_ns=t0_ns)
        self.polar = {s: PolarLink(f"sim-polar-{s}") for s in SIDES}
        self.radar_link = RadarLink()
        self.forearm = {s: ForearmTrack() for s in SIDES}
        self.schedule = [(task, trial) for task in plan.tasks for trial in range(1, plan.trials_per_task + 1)]
        self.t0_ns = self.t_ns = t0_ns
        self.trial: TaskTrial | None = None
        self.affect: AffectProcess | None = None
        self.trial_t0_ns = 0
        self.next_start_ns = t0_ns + int(plan.lead_in_s * NS_PER_S)
        self.done = False
        self.trials_run = 0
        self.state = "neutral"
        self.drive: PhysioDrive | None = None
        # per stream, the number k of its next frame, due at t0 + k/rate (`_due`)
        self._next_frame = dict.fromkeys(("signal", "camera", "face", "arm", "hr"), 1)
        self._beats: dict[str, list[int]] = {s: [] for s in SIDES}
        self._master_cmd_ns: dict[str, int] = dict.fromkeys(PAIRS, 0)
        self._assists: dict[str, str] = {}  # pair → episode id while the robot drives it
        self._cued: set[str] = set()
        self._aligning: set[str] = set()  # pairs whose arm controller waits for the master to meet the slave
        self._seq = 0
        self._hold_points: dict[tuple, np.ndarray] = {}  # hold_point's answers by their inputs (see _hold_point)
        self.annotations: list[SelfAnnotation] = []
        self._arm_links = [
            (pair, role, arm, keys.sim_arm_joints(plan.site, pair, role))
            for pair in PAIRS
            for role, arm in (("master", self.world.masters[pair]), ("slave", self.world.slaves[pair]))
        ]
        self._hands_from_masters()  # the masters start at home (folded), not at the hands' rest pose

    # inputs
    def on_joint_command(self, role: str, cmd: JointCommand) -> None:
        pair = cmd.pair
        if role == "slave":
            self.world.slaves[pair].command(np.asarray(cmd.q) if cmd.q else self.world.slaves[pair].q, cmd.gripper_m)
            return
        master = self.world.masters[pair]
        self._master_cmd_ns[pair] = self.t_ns
        if master.mode == "teach":
            master.request_mode("motion")
        if master.can_be_driven:
            master.command(np.asarray(cmd.q) if cmd.q else master.q, cmd.gripper_m)

    def on_display(self, msg: DisplayMessage) -> None:
        if msg.cue == "vibrate" and msg.episode_id:
            self._cued.add(msg.episode_id)

    def on_control_mode(self, msg: ControlMode) -> None:
        """The arm controller's mode of a pair: "aligning" asks the operator to bring the master to the slave."""
        if msg.mode == "aligning":
            self._aligning.add(msg.pair)
        else:
            self._aligning.discard(msg.pair)

    def on_assist_event(self, ev: AssistEvent) -> None:
        if self.affect is None or (ev.source == "coordinator" and ev.state not in ("aborted", "completed")):
            return
        if ev.state == "running" and ev.pair not in self._assists:
            self._assists[ev.pair] = ev.episode_id
            self.affect.on_assist_start(announced=ev.episode_id in self._cued)
        elif ev.state in ("completed", "aborted") and self._assists.get(ev.pair) == ev.episode_id:
            del self._assists[ev.pair]
            self.affect.on_assist_end()

    # the step
    def step(self, t_ns: int) -> list[Output]:
        dt = (t_ns - self.t_ns) / NS_PER_S
        if dt <= 0:
            return []
        self.t_ns = t_ns
        out: list[Output] = []
        if self.trial is None and not self.done and t_ns >= self.next_start_ns:
            out += self._start_trial()
        if self.trial is not None:
            out += self._trial_step(dt)
        else:
            self._release_idle_masters()
            self.world.step(dt)
            self.fatigue.rest(dt)
        for pair in PAIRS:
            if self.forearm[pair].due(t_ns):
                self.forearm[pair].add(t_ns, self.world.kinematics.fk(self.world.masters[pair].q))
        out += self._sensors(t_ns)
        return out

    def _start_trial(self) -> list[Output]:
        task, trial_no = self.schedule[self.trials_run]
        spec = self.tasks_cfg.task(task)
        self.trial = TaskTrial(spec, self.tasks_cfg, self.world, self.rng)
        self.affect = AffectProcess(self.traits, self.rng, self.op_cfg.affect, t0_s=0.0)
        self.trial_t0_ns = self.t_ns
        self.task_trial = (task, trial_no)
        self._assists.clear()
        return self._records(self.trial.update())

    def _trial_s(self) -> float:
        return (self.t_ns - self.trial_t0_ns) / NS_PER_S

    def _trial_step(self, dt: float) -> list[Output]:
        assert self.trial is not None and self.affect is not None
        t_s = self._trial_s()
        task = self.task_trial[0]
        difficulty = self.op_cfg.affect.task_difficulty[task - 1]
        self._align_masters(t_s)
        self._plan_reaches(t_s, difficulty)
        cmd = self.hands.command(t_s)
        for pair in PAIRS:
            master = self.world.masters[pair]
            if master.mode == "teach" and pair not in self._assists:
                master.hand_input(cmd.q[pair], cmd.gripper_m[pair])
        self._release_idle_masters()
        self.world.step(dt)
        out = self._records(self.trial.update())
        self.fatigue.work(dt, difficulty)
        pending = self.trial.pending
        ctx = AffectContext(
            task=task,
            progress=max(self.trial.progress, t_s / self.trial.spec.timeout_s),
            precision=bool(pending and cmd.precision(pending.pair)),
            fatigue=self.fatigue.level,
            assist_active=bool(self._assists),
        )
        self.state = self.affect.step(t_s, dt, ctx)
        self.state = self._scripted() or self.state
        if self.trial.done:
            out += self._end_trial()
        return out

    def _session_s(self) -> float:
        return (self.t_ns - self.t0_ns) / NS_PER_S

    def _scripted(self) -> str | None:
        """A scripted latent state (end-to-end tests: an adverse spell at a known time of the session)."""
        t = self._session_s()
        return next((state for start, stop, state in self.plan.scripted_states if start <= t < stop), None)

    def _align_masters(self, t_s: float) -> None:
        """As the display asks: a master the arm controller will not relay (it is too far from its slave, e.g.
        moved before the relay engaged) is brought to the slave's pose, and the relay ramps in from there."""
        for pair in self._aligning:
            master, slave = self.world.masters[pair], self.world.slaves[pair]
            if pair in self._assists or master.mode != "teach" or self.hands.aligning(pair, t_s):
                continue
            if float(np.max(np.abs(master.q - slave.q))) > ALIGN_GAP_RAD:
                self.hands.align(t_s, pair, slave.q, slave.gripper_m)

    def _plan_reaches(self, t_s: float, difficulty: float) -> None:
        pending = self.trial.pending if self.trial else None
        if pending is not None:
            self._withdraw_idle(pending.pair, t_s)
        if pending is None or pending.pair in self._assists or self.hands.busy(pending.pair, t_s):
            return
        if pending.pair in self._aligning:
            return  # the relay is not engaged: the slave would not follow
        others = {o.holder for o in self.trial.objects.values()} - {None, pending.pair}
        if any(self.hands.busy(p, t_s) for p in others):
            return  # the other hand is still bringing what it holds (T3's tube): wait until it is offered
        reach = self._reach(pending)
        if reach is None:
            return
        adverse = bool(self.affect and self.affect.adverse)
        try:
            self.hands.plan(t_s, reach, difficulty=difficulty, adverse=adverse, fatigue=self.fatigue.level)
        except ValueError:
            self.hands.go_rest(t_s, pending.pair)  # an unreachable aim: the hand pulls back and tries again

    def _withdraw_idle(self, working: str, t_s: float) -> None:
        """While one hand works, the other goes back to rest from where its last reach left it (over the cup it
        put a block in, say, hiding it from the camera and in the working arm's way), unless it holds something
        (T3's tube) or the robot drives it."""
        assert self.trial is not None
        holders = {o.holder for o in self.trial.objects.values()}
        for pair in PAIRS:
            if pair == working or pair in holders or pair in self._assists or pair in self._aligning:
                continue
            if self.hands.parked(pair, t_s):
                self.hands.go_rest(t_s, pair, keep_grip=True)

    def _reach(self, pending: Subgoal) -> Reach | None:
        trial = self.trial
        assert trial is not None
        pair = pending.pair
        obj = trial.objects[pending.item]
        grasp_h = self.tasks_cfg.kinds[obj.kind].grasp_height_m
        if obj.status == "held":
            pick_p = self.world.to_base(pair, self.world.tcp_position(pair))
        else:
            pick_p = trial.object_point(pending.item, "grasp", pair)
        stages = next(i.stages for i in trial.spec.items if i.name == pending.item)
        if pending.action == "lift" or (pending.action == "grasp" and "lift" in stages and "place" not in stages):
            # an item held up rather than put somewhere (T3's tube): grasp it and raise it in one reach, to where
            # the other pair reaches what it hosts
            place_p = self._hold_point(pending, obj, pick_p, self.tasks_cfg.grasp.lift_height_m + 0.02)
            return Reach(pair=pair, pick_p=pick_p, place_p=place_p, release=False, held=obj.status == "held")
        goal = pending.goal or next((g.name for g in trial.spec.goals if obj.kind in g.accepts), "")
        if not goal:
            return None
        spec = next(g for g in trial.spec.goals if g.name == goal)
        slots = [s for s, n in trial.slots(goal) if n < max(1, spec.capacity // max(1, len(trial.slots(goal))))]
        if not slots:
            slots = [s for s, _ in trial.slots(goal)]
        tcp = self.world.tcp_position(pair)
        slot = min(slots, key=lambda s: math.hypot(s.xy[0] - tcp[0], s.xy[1] - tcp[1]))
        lift = grasp_h - obj.height / 2 if slot.at_point else grasp_h + 0.4 * spec.max_release_height_m
        place_world = np.array([slot.xy[0], slot.xy[1], slot.entry_z + lift])
        return Reach(
            pair=pair,
            pick_p=pick_p,
            place_p=self.world.to_base(pair, place_world),
            place_tolerance_m=spec.tolerance_xy_m,
            held=obj.status == "held",
        )

    def _hold_point(self, pending: Subgoal, obj: TaskObject, pick_p: np.ndarray, lift_m: float) -> np.ndarray:
        """Where the holder lifts `obj` to: straight up, or offered to the pair that puts an item into it."""
        trial = self.trial
        assert trial is not None
        for goal in trial.spec.goals:
            if goal.host != pending.item:
                continue
            for item in trial.spec.items:
                if item.kind in goal.accepts and item.pair in PAIRS and item.pair != pending.pair:
                    guest = trial.objects[item.name]
                    entry_dz = self.tasks_cfg.kinds[guest.kind].grasp_height_m - guest.height / 2
                    hands = self.op_cfg.hands
                    # a search of up to ~400 IK solves (~0.1 s), asked again with the same inputs each time the
                    # reach is replanned (a failed grasp, a drop, an assist's end): the world's geometry is fixed,
                    # so the same inputs give the same point
                    key = (obj.name, obj.size, obj.yaw, obj.height, obj.base.tobytes(), pending.pair, item.pair,
                           np.asarray(pick_p, float).tobytes(), lift_m, entry_dz)  # fmt: skip
                    if key not in self._hold_points:
                        if len(self._hold_points) >= 32:
                            self._hold_points.clear()
                        self._hold_points[key] = hold_point(
                            self.world, obj, pending.pair, item.pair, pick_p, lift_m, entry_dz,
                            hands.min_clearance_m, hands.offer_clearance_m,
                        )  # fmt: skip
                    return self._hold_points[key].copy()
        return pick_p + np.array([0.0, 0.0, lift_m])

    def _release_idle_masters(self) -> None:
        """An assist's targets stopped: the master goes back to teach mode and the hand takes it up there."""
        for pair in PAIRS:
            master = self.world.masters[pair]
            if master.mode == "motion" and self.t_ns - self._master_cmd_ns[pair] > MASTER_IDLE_S * NS_PER_S:
                master.request_mode("teach")
                if self.trial is not None:
                    self.hands.sync(self._trial_s(), pair, master.q, master.gripper_m)

    def _records(self, records: list[TaskRecord]) -> list[Output]:
        out: list[Output] = []
        task, trial_no = self.task_trial
        for rec in records:
            ev = rec.as_task_event(
                t_ns=self.t_ns, participant=self.plan.participant, group=self.plan.group, task=task, trial=trial_no
            )
            out.append((keys.task_events(self.plan.site), ev))
            if self.affect is not None:
                if rec.kind == "error":
                    self.affect.on_error(rec.error or "")
                elif rec.kind == "progress" and rec.detail == "achieved":  # not a stage lost ("undone")
                    self.affect.on_subgoal_done()
        return out

    def _end_trial(self) -> list[Output]:
        assert self.trial is not None and self.affect is not None
        duration = max(self._trial_s(), 1e-3)
        task, trial_no = self.task_trial
        cfg = self.op_cfg.annotation
        flags = flag_moments(
            self.affect.timeline, duration, self.rng, cfg, errors_s=self.affect.errors_s,
            assist_starts_s=self.affect.assist_starts_s, assist_ends_s=self.affect.assist_ends_s,
        )  # fmt: skip
        rows = annotate(
            flags, self.affect.timeline, self.traits, self.rng, cfg, group=self.plan.group, task=task, trial=trial_no
        )
        out: list[Output] = []
        for flag, row in zip(flags, rows, strict=True):
            msg = SelfAnnotation(
                t_ns=self.t_ns, participant=row.participant, group=row.group, task=row.task, trial=row.trial,
                t_s=row.t_s, state=row.state, flag=flag.reason,
            )  # fmt: skip
            self.annotations.append(msg)
            out.append((keys.annotations(self.plan.site), msg))
        self.trial = None
        self.affect = None
        self.trials_run += 1
        self.done = self.trials_run >= len(self.schedule)
        self.next_start_ns = self.t_ns + int(self.plan.rest_s * NS_PER_S)
        self._hands_from_masters()
        return out

    def _hands_from_masters(self) -> None:
        """The hands start the next trial (its time 0) where the masters are, and go to rest from there: the
        planner's times are trial seconds, so a plan left from the last trial would put the master back to
        where that plan began in one step."""
        for pair in PAIRS:
            master = self.world.masters[pair]
            self.hands.sync(0.0, pair, master.q, master.gripper_m)
            self.hands.go_rest(0.0, pair)

    # sensors and cameras
    def _due(self, name: str, rate_hz: float, t_ns: int) -> bool:
        """Whether stream `name` emits at this step. Its k-th frame is due at t0 + k/rate and goes out at the
        first step at or after that (frames a long step skipped over are dropped), so a stream whose period is
        not a multiple of the step keeps its rate: 15 Hz at 100 Hz steps, not one frame every 7 steps (14.3 Hz)."""
        if rate_hz <= 0:
            return False  # a stream switched off (a calibration run needs neither cameras nor signals)
        since = t_ns - self.t0_ns
        if since < self._next_frame[name] * NS_PER_S / rate_hz - 1:
            return False
        self._next_frame[name] = math.floor((since + 1) * rate_hz / NS_PER_S) + 1
        return True

    def _fault(self, device: str) -> str | None:
        """A fault injected on `device` now: polar-<side> disconnect/flatline/clipping/dropout, radar silent,
        face lost (times are seconds from the session's start)."""
        t = self._session_s()
        return next((f for start, stop, dev, f in self.plan.faults if dev == device and start <= t < stop), None)

    def _sensors(self, t_ns: int) -> list[Output]:
        site = self.plan.site
        out: list[Output] = []
        if self._due("arm", self.plan.arm_state_hz, t_ns):
            for pair, role, arm, key in self._arm_links:
                out.append((key, arm.arm_state(t_ns, pair, role)))
        if self._due("signal", self.plan.signal_hz, t_ns):
            out += self._signals(t_ns)
        if self._due("hr", 1.0, t_ns) and self.drive is not None:
            for side in SIDES:
                if self._fault(f"polar-{side}") != "disconnect":  # a PPG fault is no link fault: HR goes on
                    note = self.polar[side].heart_rate(t_ns, self.drive.hr_bpm, self._beats[side])
                    out.append((keys.sim_ble(site, self.polar[side].device_id, "notify"), note))
                self._beats[side] = self._beats[side][-1:]
        if self._due("camera", self.plan.camera_hz, t_ns):
            out.append((keys.sim_rgbd_camera(site, self.camera.config.camera_id), self._rgbd(t_ns)))
        if self._due("face", self.plan.face_hz, t_ns):
            params = self.face.step(1.0 / self.plan.face_hz, self.state)
            rng = np.random.default_rng([self.plan.seed, self._seq])
            # the synthetic face is grey: a one-channel JPEG, whose luma and RGB decodes are the colour one's
            if self._fault("face") == "lost":  # the camera streams on; nobody is in its view
                img = render_no_face(self.plan.face_size, rng=rng, gray=True)
            else:
                img = render_face(params, self.plan.face_size, rng=rng, gray=True)
            self._seq += 1
            out.append((keys.sim_face_camera(site), encode_face_frame(t_ns, "sim-face", img, self._seq)))
        return out

    def _signals(self, t_ns: int) -> list[Output]:
        site = self.plan.site
        left, right = (math.sqrt(float(dq @ dq)) for dq in (self.world.masters[p].dq for p in ("left", "right")))
        self.drive = d = self.physio.step(1.0 / self.plan.signal_hz, self.state, self.fatigue.level, (left, right))
        out: list[Output] = []
        for side in SIDES:
            fault = self._fault(f"polar-{side}")
            ppg_fault = fault if fault in ("flatline", "clipping", "dropout") else None
            artefact = d.artefact_sides[0 if side == "left" else 1]
            t, counts = self.ppg[side].step(t_ns, d.hr_bpm, d.hrv_scale, artefact, breath_bpm=d.breath_bpm,
                                            perfusion=d.perfusion, fault=ppg_fault)  # fmt: skip
            self._beats[side] += list(self.ppg[side].pop_beats())
            chunk = self.imu[side].step(t_ns, self.forearm[side], tremor=d.tremor)
            link = self.polar[side]
            if fault == "disconnect":
                link.disconnect()  # the link is down: the sensor's data goes nowhere
                continue
            notes = link.push("ppg", t, counts)
            for kind, (ti, vi) in chunk.items():
                notes += link.push(kind, ti, vi)
            out += [(keys.sim_ble(site, link.device_id, "notify"), n) for n in notes]
        readings = self.radar.step(t_ns, d.breath_bpm, d.hr_bpm, fault="silent" if self._fault("radar") else None)
        serial = self.radar_link.encode(t_ns, readings)
        if serial is not None:
            out.append((keys.sim_serial(site, self.radar_link.device_id), serial))
        return out

    def _rgbd(self, t_ns: int) -> Message:
        fixed, moving = self.trial.bodies() if self.trial is not None else ((), ())
        color, depth = self.camera.render(self.world.state(fixed, moving), copy=False)  # encoded at once
        raw = self.plan.frames == "raw"
        return encode_rgbd(
            t_ns, self.camera.config.camera_id, color, depth, self.camera.depth_scale, self.camera.intrinsics,
            color_format="rgb8" if raw else "jpeg", depth_raw=raw,
        )  # fmt: skip


def _streams(plan: SessionPlan) -> list[np.random.Generator]:
    """The session's random streams: one per part, so that (say) the face camera's rate never changes what the
    hands do."""
    idx = int("".join(ch for ch in plan.participant if ch.isdigit()) or 0)
    streams = np.random.SeedSequence([plan.seed, GROUPS.index(plan.group), idx]).spawn(9)
    return [np.random.default_rng(s) for s in streams]


def _draw_traits(rng: np.random.Generator, plan: SessionPlan, operator: OperatorConfig) -> OperatorTraits:
    return with_traits(sample_traits(rng, plan.participant, operator.population), plan.traits)


def planned_traits(plan: SessionPlan, operator: OperatorConfig | None = None) -> OperatorTraits:
    """The traits the session of `plan` draws, without starting it (a batch study schedules by skill)."""
    return _draw_traits(_streams(plan)[0], plan, operator or load_operator_config())
