"""kraken.Robot in water: what the water adds is the regressor times the parameters (drag
aside, which needs motion), at rest it is the buoyancy of the displaced water, a sidecar
file replaces the surface's defaults, and impossible water is refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import kraken
from conftest import random_states

G = 9.80665


def test_water_adds_the_regressor_times_the_parameters() -> None:
    for name in ("lab_2dof", "kraken_7dof"):
        dry = kraken.Robot.builtin(name)
        wet = dry.submerged(1025.0)
        assert dry.water_density is None and wet.water_density == 1025.0
        assert np.all(dry.hydro_parameters() == 0.0)
        psi = wet.hydro_parameters()
        assert psi.shape == (25 * dry.dof,)
        q, _, qdd = random_states(dry.dof, 6, seed=3)
        qd = np.zeros_like(q)
        # At zero joint rate no link moves through the still water: no drag.
        share = wet.base_wrench(q, qd, qdd) - dry.base_wrench(q, qd, qdd)
        y = wet.hydro_base_regressor(q, qd, qdd)
        assert y.shape == (6, 6, 25 * dry.dof)
        np.testing.assert_allclose(share, y @ psi, atol=1e-9)
        # At rest the base carries the weight less the displaced water's: every link's rho V.
        z = np.zeros(dry.dof)
        rest = wet.base_wrench(q[0], z, z) - dry.base_wrench(q[0], z, z)
        assert rest[2] == pytest.approx(-G * psi.reshape(dry.dof, 25)[:, 0].sum(), rel=1e-12)
        # With motion the drag shows: the share is no longer the regressor's alone.
        qd = np.ones((6, dry.dof))
        moving = wet.base_wrench(q, qd, qdd) - dry.base_wrench(q, qd, qdd)
        assert np.abs(moving - wet.hydro_base_regressor(q, qd, qdd) @ psi).max() > 1e-3


def test_a_sidecar_file_replaces_the_surface_defaults(tmp_path: Path) -> None:
    wet = kraken.Robot.builtin("lab_2dof").submerged(1000.0)
    side = tmp_path / "lab.hydro.toml"
    side.write_text(
        'format = "kraken-hydro/1"\ndensity = 1000.0\n[links.link2]\nvolume_m3 = 0.0005\ncentre_m = [-0.15, 0.0, 0.0]\n'
    )
    other = kraken.Robot.builtin("lab_2dof").submerged(1000.0, hydro=side)
    psi, psi2 = wet.hydro_parameters(), other.hydro_parameters()
    assert psi2[25] == pytest.approx(0.5) and psi2[25 + 1] == pytest.approx(-0.075)
    np.testing.assert_array_equal(psi[:25], psi2[:25])
    side.write_text('format = "kraken-hydro/1"\n[links.link9]\nvolume_m3 = 0.001\n')
    with pytest.raises(kraken.KrakenError, match="link9"):
        kraken.Robot.builtin("lab_2dof").submerged(1000.0, hydro=side)


@pytest.mark.parametrize("density", [0.0, -1000.0, float("nan"), float("inf")])
def test_impossible_water_is_refused(density: float) -> None:
    with pytest.raises(kraken.KrakenError, match="density"):
        kraken.Robot.builtin("lab_2dof").submerged(density)
