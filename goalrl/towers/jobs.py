"""The per-scene job of dataset generation: sample -> simulate -> render -> encode, in one worker.

``generate_scene(config, group, index)`` is a pure function of its arguments (every scene owns the
generator ``towers.scene_rng(seed, group, index)``), so the process pool and Ray run the very same
function and any worker may build any scene in any order. It returns PNG bytes and the scene's
metadata row; the driver writes the files. Each worker process keeps one backend and one renderer.
"""

from __future__ import annotations

import inspect
import time
from dataclasses import asdict, dataclass, field
from typing import Any

from goalrl.backends.base import Backend, StabilityResult
from goalrl.core.parallel import WorkerError
from goalrl.core.registry import Registry
from goalrl.scene import Scene
from goalrl.towers import sampling as towers

MAX_ATTEMPTS = 500  # towers sampled at most per balanced scene before giving up
SIMULATED_SECONDS = 2.0  # s: the paper's simulation time
SIMULATION_HZ = 1000  # Hz: the paper's simulation rate
LEGACY_GENERATOR = "column"  # the generator of datasets whose config has no "generator" key
# What a config without the key means: the settings of datasets made before the key existed.
# ``to_dict`` leaves out a key at its legacy value, so such datasets keep their metadata.json bytes
# (and resume); ``layout.config_from`` puts the legacy value back when reading.
LEGACY = {"generator": LEGACY_GENERATOR, "camera": "fit", "settle": False}
SPEED_ONLY = ("precheck",)  # config keys that change the speed, never the bytes: not in metadata.json
# the settings ``grid.clearly_stable`` was checked at (docs/dataset.md): the precheck runs only there
# (at other rates, such as the fingerprints' 250 Hz, or on column towers, every draw is simulated)
PRECHECKED = {"backend": "pybullet", "generator": "dropper", "seconds": SIMULATED_SECONDS,
              "hz": SIMULATION_HZ}

# Camera rules by name: (scene, image side px) -> CameraSpec (see goalrl.towers.render).
CAMERAS: Registry[Any] = Registry("camera", {
    "fixed": "goalrl.towers.render:fixed_camera",
    "fit": "goalrl.towers.render:frame_camera",
    "group": "goalrl.towers.framing:group_camera",
})
DEFAULT_CAMERA = "group"  # of new datasets; datasets made before name "fixed" or "fit"


@dataclass(frozen=True)
class GenerateConfig:
    """Everything that decides a dataset's bytes (workers and executor do not)."""

    groups: tuple[str, ...]
    """scene groups, in order (see ``towers.SCENE_GROUPS``; ``all``: every paper group)"""
    per_group: int
    """scenes per group (the paper: 1000)"""
    generator: str = towers.DEFAULT_GENERATOR
    """tower generator (``towers.GENERATORS``): dropper (heightmap, Tetris-like) or column (one block
    per level, datasets made before)"""
    camera: str = DEFAULT_CAMERA
    """camera (``CAMERAS``): group (one distance per group, so that the group's towers fill the
    image: ``goalrl.towers.framing``), fixed (one distance for every group, datasets made before)
    or fit (zoomed to fit each tower, datasets made before those)"""
    settle: bool = True
    """a tower kept unstable is simulated once, past tau, until it is at rest again or ``seconds``
    end (same label and final poses as the full run, within 1 mm; docs/dataset.md); --no-settle:
    stop at tau, then run the full seconds again from t = 0, as datasets made before"""
    image_size: int = 224
    """side of the square images, px (32..800)"""
    backend: str = "pybullet"
    """physics backend that labels the towers (a simulating one: pybullet, or pymunk for 2D)"""
    seed: int = 0
    """the dataset seed; scene i of group g uses ``scene_rng(seed, g, i)``"""
    natural_rate: bool = False
    """keep the first tower sampled, whatever its label (default: balanced, even index stable)"""
    seconds: float = SIMULATED_SECONDS
    """simulated time per stability check, s (the paper: 2; at most 600)"""
    hz: int = SIMULATION_HZ
    """simulation rate, Hz (the paper: 1000; at most 100000)"""
    max_attempts: int = MAX_ATTEMPTS
    """towers sampled at most per balanced scene before giving up (1 to 1000000)"""
    precheck: bool = True
    """for a scene designated unstable, skip simulating sampled towers that statics already show
    standing far from any knife edge (``goalrl.backends.grid.clearly_stable``; only at the settings
    it was checked at, ``PRECHECKED``: pybullet, dropper towers, 2 s at 1000 Hz): the slot would
    reject them anyway. The kept tower is always simulated in full, so the
    bytes do not change (docs/dataset.md). Not in metadata.json: like the worker count, it
    decides how fast, not what"""

    def __post_init__(self) -> None:
        towers.GENERATORS.check(self.generator)
        CAMERAS.check(self.camera)

    def to_dict(self) -> dict[str, Any]:
        """The config as JSON-ready values, without the keys at their ``LEGACY`` value: datasets
        made before those choices existed have none, so their metadata.json stays byte-identical
        and they still resume."""
        d = asdict(self)
        d["groups"] = list(self.groups)
        return {k: v for k, v in d.items()
                if k not in SPEED_ONLY and (k not in LEGACY or v != LEGACY[k])}


@dataclass
class SceneOutput:
    """A finished scene: its metadata ``row``, PNG bytes, and seconds spent per stage (with
    ``precheck``, also "prechecked_towers": how many sampled towers statics let it skip, a count)."""

    row: dict[str, Any]
    image_png: bytes
    mask_png: bytes
    after_png: bytes
    timings: dict[str, float] = field(default_factory=dict)


def scene_id(group: str, index: int) -> str:
    """File stem of scene ``index`` of ``group``, e.g. ``10B-2D-Uni-00042``."""
    return f"{group}-{index:05d}"


def designated_label(config: GenerateConfig, index: int) -> bool | None:
    """The label scene ``index`` must have in a balanced dataset (even: stable); None if natural."""
    return None if config.natural_rate else index % 2 == 0


_WORKER: dict[str, Any] = {}  # per-process cache: one backend and one renderer


def _tools(config: GenerateConfig) -> tuple[Backend, Any]:
    key = (config.backend, config.image_size, config.camera)
    if _WORKER.get("key") != key:
        from goalrl.backends import make_backend
        from goalrl.towers.render import Renderer

        for old in ("backend", "renderer"):
            if old in _WORKER:
                _WORKER[old].close()
        renderer = Renderer(config.image_size, CAMERAS.get(config.camera))
        _WORKER.update(key=key, backend=make_backend(config.backend), renderer=renderer)
    return _WORKER["backend"], _WORKER["renderer"]


def sample_labelled(
    config: GenerateConfig, group: str, index: int, backend: Backend,
    clock: dict[str, float] | None = None,
) -> tuple[Scene, StabilityResult, int, int]:
    """Sample towers from the scene's own generator until one has the designated label.

    Returns (scene, result, attempts, stable attempts); WorkerError (a RuntimeError) after
    ``max_attempts``.
    ``clock`` (if given) accumulates seconds under "sample", "precheck" and "simulate". With
    ``config.precheck`` a tower that statics already show standing is not simulated for a slot
    designated unstable (``_skips``); it still counts as an attempt and as a
    stable one, as the simulation would have counted it. With ``config.settle``
    a tower that may be kept unstable is simulated on past tau until it is at rest again (stop
    reason "settled"), so its result already holds the final poses of the after frame.
    """
    clock = {} if clock is None else clock
    rng = towers.scene_rng(config.seed, group, index)
    want = designated_label(config, index)
    check = {"settle": True} if config.settle and want is not True and _settles(backend) else {}
    precheck = config.precheck and want is False and all(
        getattr(config, key) == value for key, value in PRECHECKED.items())
    stable_seen = 0
    for attempt in range(1, config.max_attempts + 1):
        t0 = time.perf_counter()
        scene = towers.sample_tower(group, rng, config.generator)
        t1 = time.perf_counter()
        clock["sample"] = clock.get("sample", 0.0) + t1 - t0
        if precheck and _skips(scene, clock):
            stable_seen += 1  # it stands: the simulation would have counted it so
            continue
        t1 = time.perf_counter()
        result = backend.check_stability(scene, seconds=config.seconds, hz=config.hz, **check)
        clock["simulate"] = clock.get("simulate", 0.0) + time.perf_counter() - t1
        stable_seen += int(result.stable)
        if want is None or result.stable == want:
            t2 = time.perf_counter()
            result = _run_to_the_end(backend, scene, config, result)
            clock["simulate"] += time.perf_counter() - t2
            if want is None or result.stable == want:
                return scene, result, attempt, stable_seen
    label = "stable" if want else "unstable"
    raise WorkerError(  # a RuntimeError: one line in the CLI
        f"no {label} tower for {scene_id(group, index)} in {config.max_attempts} attempts"
    )


def _skips(scene: Scene, clock: dict[str, float]) -> bool:
    """Whether a slot designated unstable may skip simulating ``scene``: statics leave no doubt
    that it stands (``grid.clearly_stable``), so the slot would reject it anyway. Seconds go to
    ``clock["precheck"]``, skips to ``clock["prechecked_towers"]``."""
    from goalrl.backends.grid import clearly_stable

    t0 = time.perf_counter()
    stands = clearly_stable(scene)
    clock["precheck"] = clock.get("precheck", 0.0) + time.perf_counter() - t0
    clock["prechecked_towers"] = clock.get("prechecked_towers", 0.0) + float(stands)
    return stands


def _settles(backend: Backend) -> bool:
    """Whether ``backend`` takes ``settle`` (one written before it may not: its kept unstable towers
    are then simulated again in full, as with ``settle=False``)."""
    return "settle" in inspect.signature(backend.check_stability).parameters


def _run_to_the_end(
    backend: Backend, scene: Scene, config: GenerateConfig, result: StabilityResult
) -> StabilityResult:
    """The full-run result when the backend stopped early because a block moved.

    The after-simulation frame must show the tower at t = T, not the moment a block passed tau.
    (Early "at_rest" and "settled" stops already show the final state: nothing moves any more.)
    Only ``settle=False`` (or a backend without it) gets here: the whole run again, from t = 0.
    """
    if result.stop_reason != "moved":
        return result
    return backend.check_stability(scene, seconds=config.seconds, hz=config.hz, early_exit=False)


def generate_scene(config: GenerateConfig, group: str, index: int, split: str) -> SceneOutput:
    """Build, label and render scene ``index`` of ``group``; ``split`` is recorded in its row."""
    from goalrl.towers.render import encode_png

    backend, renderer = _tools(config)
    timings: dict[str, float] = {}
    scene, result, attempts, stable_seen = sample_labelled(config, group, index, backend, timings)
    t1 = time.perf_counter()
    poses = (result.extra["final_centers"], result.extra["final_quaternions"])
    camera = CAMERAS.get(config.camera)(scene, config.image_size, group=group,
                                        generator=config.generator)
    frames = renderer.render(scene, poses, camera)
    t2 = time.perf_counter()
    image, mask, after = (encode_png(frames.rgb), encode_png(frames.mask), encode_png(frames.after))
    t3 = time.perf_counter()
    row = _row(config, group, index, split, scene, result, attempts, stable_seen)
    if config.camera != LEGACY["camera"]:  # fit: a scale per tower, and datasets made before had none
        from goalrl.towers.render import pixels_per_metre

        row["pixels_per_metre"] = round(pixels_per_metre(frames.camera), 6)
    timings.update(render=t2 - t1, encode=t3 - t2)
    return SceneOutput(row, image, mask, after, timings)


def _row(
    config: GenerateConfig, group: str, index: int, split: str, scene: Scene,
    result: StabilityResult, attempts: int, stable_seen: int,
) -> dict[str, Any]:
    sid = scene_id(group, index)
    return {
        "file_name": f"{sid}.png",
        "id": sid,
        "group": group,
        "index": index,
        "split": split,
        "seed": config.seed,
        "blocks": [b.to_dict() for b in scene.blocks],
        "stable": bool(result.stable),
        "max_displacement": float(result.max_displacement),
        "tau": float(result.tau),
        "stop_reason": result.stop_reason,
        "attempts": attempts,
        "stable_attempts": stable_seen,
    }
