"""Tests of the study figures (scenarios.plotting): every figure is drawn and non-empty."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _fake_results import fake_adaptation, fake_reaching

import scenarios
from scenarios import plotting


@pytest.fixture(scope="module")
def fake():
    return fake_adaptation()


def _png_ok(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_adaptation_figures_written(tmp_path, fake):
    written = plotting.save_study_figures(fake, tmp_path, dpi=60)
    assert set(written) == {"hand_paths", "learning_curves", "activations", "receptive_fields"}
    for path in written.values():
        _png_ok(path)


def test_reaching_figure_written(tmp_path):
    written = plotting.save_study_figures(fake_reaching(), tmp_path, dpi=60)
    assert set(written) == {"reaching", "receptive_fields"}
    for path in written.values():
        _png_ok(path)


def test_reaching_contents():
    fake = fake_reaching()
    fig = plotting.plot_reaching(fake)
    ax = fig.axes[0]
    solid = [l for l in ax.lines if l.get_linestyle() == "-" and len(l.get_xdata()) > 2]
    dashed = [l for l in ax.lines if l.get_linestyle() == "--"]
    assert len(solid) == len(dashed) == 3  # one analytic and one learned path per target
    np.testing.assert_allclose(solid[1].get_xydata(), fake.trajectories["analytic_hand"][1] * 100)
    # bars: cost per target and planner
    heights = [p.get_height() for p in fig.axes[1].patches]
    assert heights == [r.cost for r in fake.records if r.planner == "analytic"] + \
        [r.cost for r in fake.records if r.planner == "learned"]


def test_hand_paths_contents(fake):
    fig = plotting.plot_hand_paths(fake)
    axes = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title().split()[0] for ax in axes] == ["baseline", "field", "washout"]
    n_field = fake.config["n_field"]
    field_ax = axes[1]
    labels = [line.get_label() for line in field_ax.lines]
    assert "oracle (field in model)" in labels and "null-field optimum" in labels
    # one line per field trial (unlabelled) + references + markers
    assert sum(lab.startswith("_") for lab in labels) >= n_field
    assert field_ax.get_xlabel() == "hand x [cm]"
    # the hand paths are drawn in cm
    xy = field_ax.lines[0].get_xydata()
    np.testing.assert_allclose(xy, fake.trajectories["hand"][fake.config["n_baseline"]] * 100)


def test_learning_curves_units_and_phases(fake):
    fig = plotting.plot_learning_curves(fake)
    axes = fig.axes
    assert [ax.get_ylabel() for ax in axes] == ["oracle gap [mm]", "deviation [mm]", "MPD [mm]",
                                                "endpoint error [mm]"]
    # first phase line of the gap panel is the baseline trials' gap in mm
    y = axes[0].lines[0].get_ydata()
    want = [r.oracle_gap_m * 1000 for r in fake.records if r.phase == "baseline"]
    np.testing.assert_allclose(y, want)
    assert {t.get_text() for t in axes[0].texts} == {"baseline", "field", "washout"}


def test_activations_default_selection(fake):
    fig = plotting.plot_activations(fake)
    labels = [p.get_label() for p in fig.axes[0].patches]  # stairs of u(t)
    nb, nf, nw = (fake.config[k] for k in ("n_baseline", "n_field", "n_washout"))
    assert labels == [f"trial {i} ({ph})" for i, ph in
                      [(1, "baseline"), (nb, "baseline"), (nb + 1, "field"), (nb + nf, "field"),
                       (nb + nf + 1, "washout"), (nb + nf + nw, "washout")]]
    assert len(fig.axes) == 6
    values, edges, _ = fig.axes[2].patches[0].get_data()  # EF, trial 1, drawn over [t_0, t_N]
    np.testing.assert_array_equal(values, fake.trajectories["U"][0, :, 2])
    np.testing.assert_allclose(edges, fake.trajectories["t"])


def test_figures_from_loaded_results(tmp_path, fake):
    fake.save(tmp_path, figures=False)
    loaded = scenarios.StudyResult.load(tmp_path)
    written = plotting.save_study_figures(loaded, tmp_path / "again", dpi=60)
    assert len(written) == 4


def test_missing_trajectory_is_a_clear_error(fake):
    broken = dataclasses.replace(fake, trajectories={k: v for k, v in fake.trajectories.items()
                                                     if k != "hand"})
    with pytest.raises(KeyError, match="no 'hand'"):
        plotting.plot_hand_paths(broken)


def test_field_arrow_points_along_the_push(fake):
    # constant +2 N: the push is along e_perp = (start->target direction) rotated by +90 deg
    fig = plotting.plot_hand_paths(fake)
    field_ax = [ax for ax in fig.axes if ax.get_title().startswith("field")][0]
    arrows = [t for t in field_ax.texts if hasattr(t, "xyann") and t.arrow_patch is not None]
    assert len(arrows) == 1
    d = np.subtract(arrows[0].xy, arrows[0].xyann)
    e = fake.trajectories["target_hand"] - fake.trajectories["start_hand"]
    e_perp = np.array([-e[1], e[0]]) / np.hypot(*e)
    np.testing.assert_allclose(d / np.hypot(*d), e_perp, atol=1e-12)
    assert any(t.get_text() == "field 2 N" for t in field_ax.texts)


def test_activation_states_drawn_for_activation_plants(fake):
    X = np.concatenate([fake.trajectories["X"], np.full(fake.trajectories["X"].shape[:2] + (6,), 0.25)],
                       axis=2)
    X[0, :, 4 + 3] = np.linspace(0, 1, X.shape[1])  # EE activation of trial 1
    tr = dict(fake.trajectories, X=X)
    fig = plotting.plot_activations(dataclasses.replace(fake, trajectories=tr))
    ee = fig.axes[3]
    np.testing.assert_allclose(ee.lines[0].get_ydata(), X[0, :, 7])
    assert "activation a" in fig.axes[0].get_ylabel()
    # Kawato-like 4-state X: commands only
    assert not plotting.plot_activations(fake).axes[0].lines


def test_learning_curve_exponential_fits_recover_tau():
    # the fake field trials converge as exp(-k / 1.5), the washout aftereffect as exp(-k / 1.2);
    # both fits are of the oracle gap (the same measure), drawn on its panel
    fake = fake_adaptation(n_baseline=3, n_field=8, n_washout=5)
    fig = plotting.plot_learning_curves(fake)
    texts = [t.get_text() for ax in fig.axes[:2] if ax.get_legend() for t in ax.get_legend().get_texts()]
    assert texts == ["field: exp. fit tau = 1.5 trials, R\u00b2 = 1.00",
                     "washout: exp. fit tau = 1.2 trials, R\u00b2 = 1.00"]


def test_a_washout_step_is_not_drawn_as_an_exponential():
    # an overshooting washout: back at the null path after one trial, then wobbling
    fake = fake_adaptation(n_baseline=3, n_field=8, n_washout=5)
    gaps = [0.05, 0.004, 0.006, 0.003, 0.005]
    wash = [i for i, r in enumerate(fake.records) if r.phase == "washout"]
    recs = list(fake.records)
    for i, g in zip(wash, gaps):
        recs[i] = dataclasses.replace(recs[i], oracle_gap_m=g)
    step = dataclasses.replace(fake, records=tuple(recs))
    fit = step.learning_fits()["washout"]
    assert not fit["accepted"] and fit["reason"]
    fig = plotting.plot_learning_curves(step)
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert texts[0].startswith("field: exp. fit tau = 1.5")
    assert texts[1] == f"washout: no exp. fit ({fit['reason']})"
    assert sum(1 for line in fig.axes[0].lines if line.get_linestyle() == "--") == 1


def test_writer_knows_every_figure_name():
    # StudyResult.save removes stale figures by name; a new figure must be added to its list
    from scenarios.plotting import _study
    from scenarios import _results

    names = {n for n, _ in _study.ADAPTATION_FIGURES + _study.REACHING_FIGURES}
    assert names <= set(_results.FIGURE_NAMES)


def test_receptive_field_titles_name_the_base_model(fake):
    import copy

    fig = plotting.plot_receptive_fields(fake)
    assert [ax.get_title() for ax in fig.axes[:2]] == ["qdd1: 12 RFs", "qdd2: 9 RFs"]
    gp = copy.copy(fake)
    object.__setattr__(gp, "config", {**fake.config,
                                      "model": {"learner": "gp-lwpr", "gp_points": 1000}})
    object.__setattr__(gp, "trajectories", {**fake.trajectories,
                                            "rf_centers_0": np.empty((0, 10)),
                                            "rf_centers_1": np.empty((0, 10)),
                                            "fast_rf_centers_0": np.zeros((3, 10)),
                                            "fast_rf_centers_1": np.zeros((4, 10))})
    titles = [ax.get_title() for ax in plotting.plot_receptive_fields(gp).axes[:2]]
    assert titles == ["qdd1: 3 fast RFs on a GP base of 1000 centres (not drawn)",
                      "qdd2: 4 fast RFs on a GP base of 1000 centres (not drawn)"]


def test_identical_receptive_fields_share_one_panel(fake):
    import copy

    same = copy.copy(fake)
    c = fake.trajectories["rf_centers_0"]
    object.__setattr__(same, "trajectories", {**fake.trajectories, "rf_centers_1": c.copy()})
    fig = plotting.plot_receptive_fields(same)
    titled = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title() for ax in titled] == [
        f"qdd1, qdd2 (the same centres): {c.shape[0]} RFs"]


def test_a_far_field_ignoring_level_does_not_set_the_scale(fake):
    # the field-ignoring plan 2 m off in the field: marked at the edge, the trials keep the axis
    refs = dict(fake.references)
    far = {ph: dataclasses.replace(r, oracle_gap_m=2.0) for ph, r in refs["field_ignoring"].items()}
    res = dataclasses.replace(fake, references={**refs, "field_ignoring": far})
    fig = plotting.plot_learning_curves(res)
    ax = fig.axes[0]
    gaps = [1e3 * r.oracle_gap_m for r in fake.records]
    assert ax.get_ylim()[1] < 1.2 * max(gaps) < 2000
    marks = [t.get_text() for t in ax.texts if "off scale" in t.get_text()]
    assert marks and all(m.startswith("field-ignoring 2000 mm") for m in marks)
    labels = fig.legends[0].get_texts()
    assert any("null-field plan executed in the field" in t.get_text() for t in labels)


@pytest.mark.parametrize("plant, field, text", [
    ("kawato", {"kind": "constant", "magnitude": 2.0}, "(kawato, constant 2 N field)"),
    ("todorov-li", {"kind": "curl", "magnitude": 0.25},
     "(todorov-li, curl field 0.25 x Shadmehr)"),
])
def test_every_study_figure_title_names_the_plant_and_the_field(fake, plant, field, text):
    # the study's name stays as given (``--print-study`` of one study is the same for every
    # field apart from the field); the titles say which arm and which field were run
    res = dataclasses.replace(fake, config={**fake.config, "name": "default-adaptation",
                                            "plant": plant, "field": field})
    for draw in (plotting.plot_hand_paths, plotting.plot_learning_curves,
                 plotting.plot_activations, plotting.plot_receptive_fields):
        title = draw(res)._suptitle.get_text()
        assert f"default-adaptation {text}" in title, (draw.__name__, title)
