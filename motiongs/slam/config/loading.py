"""Reading configs: YAML files with ``inherit_from`` chains, ``--set`` overrides, value checks, saving."""

from __future__ import annotations

import dataclasses
import typing
from importlib import resources
from pathlib import Path

import yaml

from motiongs.errors import ConfigError
from motiongs.slam.config import schema
from motiongs.slam.config.schema import Config


def _coerce(value, tp, where: str):
    """Check/convert a YAML value to a dataclass field type; errors name the key."""
    origin = typing.get_origin(tp)
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{where}: expected true/false, got {value!r}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise ConfigError(f"{where}: expected an integer, got {value!r}")
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise ConfigError(f"{where}: expected a string, got {value!r}")
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            raise ConfigError(f"{where}: expected a list of {len(args)} values, got {value!r}")
        return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    return value


def apply_mapping(obj, data: dict, where: str) -> None:
    """Set the fields of the dataclass ``obj`` from a nested mapping; unknown keys and wrong types are
    ConfigErrors naming ``where`` and the key."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping, got {data!r}")
    hints = typing.get_type_hints(type(obj))
    names = {f.name for f in dataclasses.fields(obj)}
    for key, value in data.items():
        if key not in names:
            raise ConfigError(f"{where}: unknown key '{key}' (known: {', '.join(sorted(names))})")
        tp = hints[key]
        if dataclasses.is_dataclass(tp):
            apply_mapping(getattr(obj, key), value, f"{where}.{key}")
        else:
            setattr(obj, key, _coerce(value, tp, f"{where}.{key}"))


def _find(name: str | Path, base: Path | None) -> Path:
    p = Path(name)
    for cand in ([base / p] if base else []) + [p]:
        if cand.is_file():
            return cand
    root = resources.files("motiongs.configs")
    # shipped names: "motiongs.yaml", "ablation/a3.yaml", or just "a3" / "motiongs"
    for cand_name in (str(name), f"{name}.yaml", f"ablation/{name}.yaml"):
        shipped = root.joinpath(cand_name)
        if shipped.is_file():
            return Path(str(shipped))
    raise ConfigError(f"config file not found: {name}")


def _load_chain(path: Path, seen: tuple = ()) -> list[tuple[Path, dict]]:
    if path.resolve() in seen:
        raise ConfigError(f"{path}: inherit_from forms a cycle")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: not valid YAML ({e})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping")
    parent = data.pop("inherit_from", None)
    chain = _load_chain(_find(parent, path.parent), seen + (path.resolve(),)) if parent else []
    return chain + [(path, data)]


def parse_override(text: str) -> tuple[list[str], object]:
    """'tracking.iters=50' -> (['tracking', 'iters'], 50); the value is parsed as YAML."""
    if "=" not in text:
        raise ConfigError(f"override {text!r}: expected section.key=value")
    key, raw = text.split("=", 1)
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        value = raw
    return key.strip().split("."), value


def apply_yaml(obj, path: str | Path) -> None:
    """Apply a YAML file and its ``inherit_from`` chain (parents first) to the dataclass ``obj``.
    ``path`` is a file or the name of a config shipped in ``motiongs.configs``. Shared by the SLAM
    configs and the simulator's parameters, so both read YAML the same way."""
    for file, data in _load_chain(_find(path, None)):
        apply_mapping(obj, data, str(file))


def load_config(path: str | Path | None = None, overrides: typing.Sequence[str] = ()) -> Config:
    """Defaults <- YAML chain (inherit_from) <- overrides."""
    cfg = Config()
    if path is not None:
        apply_yaml(cfg, path)
    for text in overrides:
        keys, value = parse_override(text)
        nested: object = value
        for k in reversed(keys):
            nested = {k: nested}
        apply_mapping(cfg, nested, f"--set {text}")
    validate(cfg)
    return cfg


def validate(cfg: Config) -> None:
    """Value checks the types alone cannot make; each error names the key."""
    checks = [
        (cfg.system.input in ("blurred", "sharp"), "system.input must be 'blurred' or 'sharp'"),
        (1 <= cfg.blur.n_min <= cfg.blur.n0 <= cfg.blur.n_max, "blur: need 1 <= n_min <= n0 <= n_max"),
        (cfg.blur.max_subframe_px >= 0.0, "blur.max_subframe_px must be >= 0 (0 = off)"),
        (0.0 <= cfg.blur.motion_quantile <= 1.0, "blur.motion_quantile must lie in [0, 1]"),
        (cfg.blur.weights in schema.BLUR_WEIGHT_RULES,
         f"blur.weights must be one of {', '.join(schema.BLUR_WEIGHT_RULES)}"),
        (cfg.blur.motion_model in schema.BLUR_MOTION_MODELS,
         f"blur.motion_model must be one of {', '.join(schema.BLUR_MOTION_MODELS)}"),
        (cfg.tracking.converge_on in ("all", "mid"), "tracking.converge_on must be 'all' or 'mid'"),
        (cfg.tracking.exposure_params in ("start_end", "mid_span"),
         "tracking.exposure_params must be 'start_end' or 'mid_span'"),
        (cfg.tracking.event_moves in ("exposure", "span"), "tracking.event_moves must be 'exposure' or 'span'"),
        (cfg.mapping.event_moves in ("all", "poses", "geometry"),
         "mapping.event_moves must be 'all', 'poses' or 'geometry'"),
        (cfg.tracking.span_lr_scale >= 0.0, "tracking.span_lr_scale must be >= 0"),
        (cfg.tracking.bend_start_iter >= 0 and cfg.tracking.bend_prior >= 0.0 and cfg.tracking.motion_prior >= 0.0,
         "tracking: need bend_start_iter >= 0, bend_prior >= 0 and motion_prior >= 0"),
        # a late bend past the last iteration never joins the tracker: with fewer iterations (a quick run)
        # the bent path would silently be eq. 2's geodesic in tracking
        (cfg.blur.motion_model != "quadratic" or cfg.tracking.iters == 0
         or cfg.tracking.bend_start_iter < cfg.tracking.iters,
         f"tracking.bend_start_iter ({cfg.tracking.bend_start_iter}) must be below tracking.iters "
         f"({cfg.tracking.iters}) with blur.motion_model quadratic, or the bend never joins the tracker"),
        # the keyframes' retrack and the retrack's L_LI are parts of the final retrack: alone either would
        # silently do nothing
        (cfg.tracking.final_retrack or not cfg.tracking.final_retrack_keyframes,
         "tracking.final_retrack_keyframes needs tracking.final_retrack=true"),
        (cfg.tracking.final_retrack or not cfg.tracking.retrack_event_loss,
         "tracking.retrack_event_loss needs tracking.final_retrack=true"),
        (cfg.loss.event_tracking_scale >= 0.0, "loss.event_tracking_scale must be >= 0"),
        (cfg.keyframes.window > cfg.keyframes.protect_newest >= 1,
         "keyframes: need window > protect_newest >= 1"),
        (0.0 <= cfg.keyframes.overlap <= 1.0, "keyframes.overlap must lie in [0, 1]"),
        (0.0 <= cfg.keyframes.min_coverage <= 1.0, "keyframes.min_coverage must lie in [0, 1]"),
        (cfg.tracking.iters >= 0 and cfg.mapping.iters >= 0, "tracking.iters and mapping.iters must be >= 0"),
        (cfg.mapping.bootstrap_keyframes >= 0 and cfg.mapping.bootstrap_iters >= 0,
         "mapping.bootstrap_keyframes and mapping.bootstrap_iters must be >= 0"),
        (cfg.mapping.sample_stride >= 1, "mapping.sample_stride must be >= 1"),
        (cfg.start.sweep_frame >= 0, "start.sweep_frame must be >= 0"),
        (cfg.start.sweep_planes >= 3, "start.sweep_planes must be >= 3"),
        (cfg.start.sweep_rounds >= 1, "start.sweep_rounds must be >= 1"),
        (0.0 < cfg.start.sweep_near < cfg.start.sweep_far, "start: need 0 < sweep_near < sweep_far"),
        (cfg.start.sweep_patch >= 1 and cfg.start.sweep_patch % 2 == 1, "start.sweep_patch must be odd and >= 1"),
        (-1.0 <= cfg.start.sweep_min_score <= 1.0, "start.sweep_min_score must lie in [-1, 1]"),
        (cfg.start.sweep_fill_sigma > 0.0, "start.sweep_fill_sigma must be > 0"),
        (cfg.start.sweep_median >= 1 and cfg.start.sweep_median % 2 == 1, "start.sweep_median must be odd and >= 1"),
        (0.0 <= cfg.start.sweep_plane_inliers <= 1.0, "start.sweep_plane_inliers must lie in [0, 1]"),
        (cfg.start.sweep_plane_tolerance > 0.0, "start.sweep_plane_tolerance must be > 0"),
        (0.0 <= cfg.mapping.seed_margin <= 0.5, "mapping.seed_margin must lie in [0, 0.5]"),
        (cfg.system.downscale >= 1, "system.downscale must be >= 1"),
        (cfg.system.eval_every >= 1, "system.eval_every must be >= 1"),
        (cfg.mapping.min_covisible >= 0 and cfg.mapping.unconfirmed_keyframes >= 1,
         "mapping: need min_covisible >= 0 and unconfirmed_keyframes >= 1"),
        (cfg.events.streak_lr >= 0.0, "events.streak_lr must be >= 0"),
        (cfg.events.li_window in schema.LI_WINDOWS, f"events.li_window must be one of {', '.join(schema.LI_WINDOWS)}"),
        (cfg.events.pixel_alignment in schema.PIXEL_ALIGNMENTS,
         f"events.pixel_alignment must be one of {', '.join(schema.PIXEL_ALIGNMENTS)}"),
        (cfg.events.li_resolution in schema.LI_RESOLUTIONS,
         f"events.li_resolution must be one of {', '.join(schema.LI_RESOLUTIONS)}"),
        (cfg.events.li_gain in schema.LI_GAINS, f"events.li_gain must be one of {', '.join(schema.LI_GAINS)}"),
        (cfg.events.li_interp in schema.LI_INTERPS, f"events.li_interp must be one of {', '.join(schema.LI_INTERPS)}"),
        (cfg.events.li_coverage in schema.LI_COVERAGES,
         f"events.li_coverage must be one of {', '.join(schema.LI_COVERAGES)}"),
        (cfg.events.add_energy in schema.ADD_ENERGIES,
         f"events.add_energy must be one of {', '.join(schema.ADD_ENERGIES)}"),
        (0.0 < cfg.events.li_gain_bounds[0] <= 1.0 <= cfg.events.li_gain_bounds[1],
         "events.li_gain_bounds must be (low, high) with 0 < low <= 1 <= high"),
        (cfg.system.device == "auto" or cfg.system.device.split(":")[0] in ("cpu", "cuda"),
         "system.device must be auto, cpu, cuda or cuda:N"),
    ]
    for ok, message in checks:
        if not ok:
            raise ConfigError(message)


def config_to_dict(cfg: Config) -> dict:
    d = dataclasses.asdict(cfg)
    return {k: {kk: list(vv) if isinstance(vv, tuple) else vv for kk, vv in v.items()} for k, v in d.items()}


def save_config(cfg: Config, path: str | Path) -> None:
    Path(path).write_text(yaml.safe_dump(config_to_dict(cfg), sort_keys=False))
