"""Figures (matplotlib, Agg backend; optional: ``pip install tg1d[plot]``).

:func:`demo_figures` draws the paper's figures 4-7 for the study of SPEC section 7;
:func:`fit_figures` compares a model with observations at their sections.
"""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _files

__all__ = ["available", "demo_figures", "fit_figures"]

_STYLES = {
    "truth": dict(color="k", lw=2.0, label="truth"),
    "estimate": dict(color="tab:blue", lw=1.4, ls="--", label="estimate"),
    "prior": dict(color="tab:red", lw=1.2, ls=":", label="a priori"),
}


def available() -> bool:
    """Is matplotlib importable? (selects the Agg backend when it is)"""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot  # noqa: F401
    except Exception:
        return False
    return True


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _row(sim, t: float) -> int:
    return int(np.argmin(np.abs(np.asarray(sim.t) - t)))


def _col(sim, z: float) -> int:
    return int(np.argmin(np.abs(np.asarray(sim.z) - z)))


def demo_figures(
    truth_sim,
    estimate_sim,
    prior_sim,
    out_dir: Union[str, Path],
    instants: Sequence[float] = (5e-3, 9e-3),
    z_mid: Optional[float] = None,
    labels: Tuple[str, str, str] = ("truth", "estimate (33 x 100)", "a priori"),
    dpi: int = 110,
) -> List[Path]:
    """The figures of the study: area, flux and pressure along z at two instants (figures 4, 5,
    7 of the paper), area and flux at mid-vessel over time (figure 6), each with the truth, the
    estimate and the a-priori model. Returns the written paths."""
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sims = [("truth", truth_sim, labels[0]), ("estimate", estimate_sim, labels[1]), ("prior", prior_sim, labels[2])]
    if z_mid is None:
        z = np.asarray(truth_sim.z)
        z_mid = 0.5 * (z[0] + z[-1])
    paths = []

    def along_z(field: str, ylabel: str, name: str, title: str) -> None:
        fig, axes = plt.subplots(1, len(instants), figsize=(5.2 * len(instants), 3.8), sharey=True)
        axes = np.atleast_1d(axes)
        for ax, t in zip(axes, instants):
            for key, sim, lab in sims:
                if sim is None:
                    continue
                k = _row(sim, t)
                st = dict(_STYLES[key])
                st["label"] = lab
                ax.plot(sim.z, getattr(sim, field)[k], **st)
            ax.set_title(f"t = {t:g} s")
            ax.set_xlabel("z (cm)")
            ax.grid(alpha=0.3)
        axes[0].set_ylabel(ylabel)
        axes[0].legend(fontsize=8)
        fig.suptitle(title)
        fig.tight_layout()
        p = out / name
        _files.savefig(fig, p, dpi)
        plt.close(fig)
        paths.append(p)

    along_z("area", "A (cm$^2$)", "fig4_area_along_z.png", "Area along the vessel")
    along_z("flux", "Q (cm$^3$/s)", "fig5_flux_along_z.png", "Flux along the vessel")

    fig, axes = plt.subplots(1, 2, figsize=(10.4, 3.8))
    for ax, field, ylabel in zip(axes, ("area", "flux"), ("A (cm$^2$)", "Q (cm$^3$/s)")):
        for key, sim, lab in sims:
            if sim is None:
                continue
            j = _col(sim, z_mid)
            st = dict(_STYLES[key])
            st["label"] = lab
            ax.plot(sim.t, getattr(sim, field)[:, j], **st)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"At mid-vessel, z = {z_mid:g} cm")
    fig.tight_layout()
    p = out / "fig6_midvessel_over_time.png"
    _files.savefig(fig, p, dpi)
    plt.close(fig)
    paths.append(p)

    along_z("pressure", "P (dyn/cm$^2$)", "fig7_pressure_along_z.png", "Pressure along the vessel")
    return paths


def fit_figures(
    obs,
    model_sim,
    out_dir: Union[str, Path],
    start_sim=None,
    max_sections: int = 4,
    dpi: int = 110,
) -> List[Path]:
    """Observed vs modelled area and flux over time at (up to ``max_sections``) observation
    sections. Returns the written paths."""
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    zs = np.asarray(obs.z)
    pick = np.unique(np.linspace(0, len(zs) - 1, min(max_sections, len(zs))).round().astype(int))
    fig, axes = plt.subplots(2, len(pick), figsize=(3.6 * len(pick) + 1, 6), squeeze=False)
    for c, j in enumerate(pick):
        for r, (field, ylabel) in enumerate((("area", "A (cm$^2$)"), ("flux", "Q (cm$^3$/s)"))):
            ax = axes[r, c]
            data = np.asarray(getattr(obs, field))[:, j]
            ax.plot(obs.t, data, "o", ms=3, color="k", label="data")
            for sim, key, lab in ((start_sim, "prior", "start"), (model_sim, "estimate", "model")):
                if sim is None:
                    continue
                k = _col(sim, zs[j])
                st = dict(_STYLES[key])
                st["label"] = lab
                ax.plot(sim.t, getattr(sim, field)[:, k], **st)
            if r == 0:
                ax.set_title(f"z = {zs[j]:g} cm")
            if c == 0:
                ax.set_ylabel(ylabel)
            if r == 1:
                ax.set_xlabel("t (s)")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    p = out / "fit_at_sections.png"
    _files.savefig(fig, p, dpi)
    plt.close(fig)
    return [p]
