import pytest

from motiongs.errors import ConfigError
from motiongs.slam.config import Config, load_config, save_config


def test_defaults_are_the_papers():
    cfg = Config()
    assert cfg.blur.n0 == 9 and cfg.events.beta == 0.05 and cfg.events.tau == 9.0
    assert (cfg.loss.lambda_evt, cfg.loss.lambda_photo, cfg.loss.lambda_shape) == (2.0, 1.0, 0.2)


def test_inherit_override_and_roundtrip(tmp_path):
    (tmp_path / "base.yaml").write_text("tracking:\n  iters: 7\nblur:\n  n0: 5\n")
    (tmp_path / "child.yaml").write_text("inherit_from: base.yaml\nblur:\n  n_max: 11\n")
    cfg = load_config(tmp_path / "child.yaml", ["tracking.lr_rot=0.5", "method.event_loss=false"])
    assert (cfg.tracking.iters, cfg.blur.n0, cfg.blur.n_max, cfg.tracking.lr_rot) == (7, 5, 11, 0.5)
    assert cfg.method.event_loss is False
    save_config(cfg, tmp_path / "resolved.yaml")
    again = load_config(tmp_path / "resolved.yaml")
    assert again == cfg


@pytest.mark.parametrize("text,needle", [
    ("tracking:\n  itres: 3\n", "unknown key 'itres'"),
    ("tracking:\n  iters: fast\n", "expected an integer"),
    ("method:\n  blur_model: 1\n", "expected true/false"),
    ("nosection: {}\n", "unknown key 'nosection'"),
    ("tracking: [1, 2\n", "not valid YAML"),
])
def test_bad_config_is_named(tmp_path, text, needle):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=needle):
        load_config(p)


def test_missing_config_file():
    with pytest.raises(ConfigError, match="not found"):
        load_config("/nonexistent/x.yaml")


ABLATIONS = {  # paper, Ablation Study: (blur_model, event_loss, spatial_modulation, temporal_modulation)
    "a0": (False, False, False, False),
    "a1": (True, False, False, False),
    "a2": (True, True, False, False),
    "a3": (True, True, True, False),
    "a4": (True, True, False, True),
    "a5": (True, True, True, True),
}


@pytest.mark.parametrize("name", sorted(ABLATIONS))
def test_ablations_load_by_shipped_name(name):
    for ref in (name, f"ablation/{name}.yaml"):
        cfg = load_config(ref)
        m = cfg.method
        assert (m.blur_model, m.event_loss, m.spatial_modulation, m.temporal_modulation) == ABLATIONS[name]
        # everything else comes from motiongs.yaml: the paper's values
        assert cfg.blur.n0 == 9 and cfg.events.beta == 0.05 and cfg.loss.lambda_evt == 2.0
        assert cfg.loss.lambda_shape == 0.2 and cfg.events.tau == 9.0


def test_shipped_defaults_match_dataclasses():
    shipped, plain = load_config("motiongs.yaml"), Config()
    plain.system.sequential = shipped.system.sequential  # the product runs front/back-end concurrently
    assert shipped == plain


@pytest.mark.parametrize("override,needle", [
    ("system.input=blury", "system.input"),
    ("blur.n_min=20", "n_min <= n0"),
    ("blur.max_subframe_px=-0.5", "max_subframe_px"),
    ("blur.motion_quantile=1.5", "motion_quantile"),
    ("keyframes.window=2", "protect_newest"),
    ("system.device=tpu", "system.device"),
    ("tracking.converge_on=both", "converge_on"),
    ("mapping.unconfirmed_keyframes=0", "unconfirmed_keyframes"),
    ("events.streak_lr=-1", "streak_lr"),
    ("events.li_window=bins", "li_window must be one of interval, cumulative"),
    ("events.li_gain=auto", "li_gain must be one of fixed, fitted"),
    ("events.li_interp=spline", "li_interp must be one of linear, cubic"),
    ("events.li_coverage=none", "li_coverage must be one of complete, detached"),
    ("blur.weights=simpson", "blur.weights must be one of equal, trapezoid"),
    ("events.li_gain_bounds=[2.0,4.0]", "li_gain_bounds"),
    ("tracking.motion_prior=-1", "motion_prior >= 0"),
    ("tracking.bend_prior=-0.5", "bend_prior >= 0"),
    ("tracking.final_retrack_keyframes=true", "final_retrack_keyframes needs tracking.final_retrack=true"),
    ("tracking.retrack_event_loss=true", "retrack_event_loss needs tracking.final_retrack=true"),
    ("tracking.nope=1", "unknown key 'nope'"),
    ("tracking.iters", "expected section.key=value"),
])
def test_bad_override_is_named(override, needle):
    with pytest.raises(ConfigError, match=needle):
        load_config("a5", [override])


def test_best_config_is_the_suite_row_it_names():
    """configs/best.yaml is row A2-map-bend-late-gap-retrack-evt05-photoref-kfr-gba300 of tools/suite_rows.py
    (run by tools/run_suite.py): the form the results name best, runnable by name, and the row that measured it,
    kept equal."""
    from conftest import load_tool

    config, overrides = load_tool("run_suite").VARIANTS["A2-map-bend-late-gap-retrack-evt05-photoref-kfr-gba300"]
    best = load_config("best")
    assert best == load_config(config, overrides)
    assert best != load_config(config)  # the departures are there
    assert best.loss.lambda_evt == 0.5 and not best.loss.event_in_tracking and best.tracking.final_retrack
    assert not best.mapping.final_refine_event_loss and best.tracking.final_retrack_keyframes
    assert best.mapping.final_ba_iters == 300


def test_a_late_bend_past_the_last_tracking_iteration_is_named():
    with pytest.raises(ConfigError, match=r"bend_start_iter \(50\) must be below tracking.iters \(40\)"):
        load_config("best", ["tracking.iters=40"])
    assert load_config("best", ["tracking.iters=40", "tracking.bend_start_iter=20"]).tracking.iters == 40
    assert load_config("a2", ["tracking.iters=40", "tracking.bend_start_iter=50"])  # geodesic: no bend to wait
