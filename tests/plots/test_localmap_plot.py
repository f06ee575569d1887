"""The bird's-eye plot: obstacle width labels that say what they are and do not overlap."""

from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")

from lasercal.plots.localmap import _width_labels  # noqa: E402


def _ob(left, right, near):
    return SimpleNamespace(left_m=left, right_m=right, near_m=near, width_m=left - right)


def test_neighbouring_width_labels_are_lifted_apart_and_distant_ones_are_not():
    # two narrow posts 0.1 m apart at the same range, a third far to the right
    labels = _width_labels([_ob(0.05, 0.0, 1.0), _ob(0.15, 0.10, 1.0), _ob(-0.6, -0.7, 1.0)])
    by_width_x = {round(x, 3): lift for x, _, lift, _ in labels}
    assert sorted(by_width_x.values()) == [0.0, 0.0, 10.0]
    assert by_width_x[0.65] == 0.0                       # the far one stays put
    assert {round(w, 2) for *_, w in labels} == {0.05, 0.1}


def test_birdseye_labels_name_the_width(tmp_path):
    import matplotlib.pyplot as plt

    from tests.sensing.test_reconstruct import BOX, RIG, _image
    import numpy as np

    from lasercal.plots.localmap import plot_birdseye
    from lasercal.sensing.pipeline import FramePipeline

    _, _, fm = FramePipeline(RIG)(_image(BOX, np.random.default_rng(3)))
    assert fm.obstacles
    fig, ax = plt.subplots()
    plot_birdseye(ax, fm)
    texts = [t.get_text() for t in ax.texts]
    assert texts and all(t.startswith("w ") and t.endswith(" m") for t in texts)
    assert "obstacle at its nearest (w: width)" in [t.get_text() for t in
                                                     ax.get_legend().get_texts()]
    plt.close(fig)
