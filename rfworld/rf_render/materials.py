"""Radio materials: permittivity models and surface roughness, and what they give at a radar's band.

Each material is a dielectric with the frequency model of ITU-R P.2040 (Table 3),
relative permittivity eta' = a f^b and conductivity sigma = c f^d [S/m] with f in GHz, so the complex
relative permittivity is eps = eta' - j 17.98 sigma / f. From it, at the band's centre frequency:

- the normal-incidence Fresnel amplitude reflection coefficient Gamma = (1 - n) / (1 + n), n = sqrt(eps);
- the interface amplitude transmission sqrt(1 - |Gamma|^2) (power conserved across the interface);
- the field attenuation inside the material, alpha = k0 |Im n| [1/m] (a ray crossing a solid of
  thickness L loses exp(-alpha L) in amplitude between its entry and exit faces);
- the diffuse fraction from the Rayleigh roughness criterion, 1 - exp(-(4 pi h / lambda)^2), for a
  surface height deviation h [m].

So one table serves 5-8 GHz and 77 GHz alike: walls that pass a few dB at 6 GHz are nearly opaque at
77 GHz, and surfaces smooth at 5 cm wavelengths turn diffuse at 4 mm. Meshes are closed solids (walls,
furniture, bodies), so a wall's loss follows from its real thickness in the mesh.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfworld.errors import InputError

SPEED_OF_LIGHT_MPS = 299_792_458.0


@dataclass(frozen=True)
class Material:
    """A dielectric (or a conductor) by its ITU-R P.2040 parameters.

    Attributes:
      name: material name used by scene meshes.
      eta_a, eta_b: relative permittivity eta' = a f^b, f in GHz [1].
      sigma_c, sigma_d: conductivity sigma = c f^d, f in GHz [S/m].
      roughness_m: rms surface height deviation h [m].
      conductor: True for metal (perfect reflector, opaque).
      source: where the parameters come from.
    """

    name: str
    eta_a: float
    eta_b: float
    sigma_c: float
    sigma_d: float
    roughness_m: float
    conductor: bool = False
    source: str = "ITU-R P.2040-3 Table 3"

    def permittivity(self, frequency_hz: float) -> complex:
        """Complex relative permittivity eta' - j 17.98 sigma / f at ``frequency_hz`` [1]."""
        f = frequency_hz / 1e9
        eta = self.eta_a * f**self.eta_b
        sigma = self.sigma_c * f**self.sigma_d
        return complex(eta, -17.98 * sigma / f)

    def at(self, frequency_hz: float) -> BandProperties:
        """Reflection, transmission, attenuation and diffuse fraction at ``frequency_hz``."""
        lam = SPEED_OF_LIGHT_MPS / frequency_hz
        diffuse = 1.0 - float(np.exp(-((4 * np.pi * self.roughness_m / lam) ** 2)))
        if self.conductor:
            return BandProperties(self.name, 1.0, 0.0, float("inf"), diffuse)
        n = np.sqrt(self.permittivity(frequency_hz))
        gamma = abs((1 - n) / (1 + n))
        alpha = 2 * np.pi / lam * abs(n.imag)
        return BandProperties(self.name, gamma, float(np.sqrt(1 - gamma**2)), alpha, diffuse)


@dataclass(frozen=True)
class BandProperties:
    """A material at one frequency.

    Attributes:
      name: material name.
      reflection_amplitude: |Gamma| at normal incidence [1].
      interface_transmission: amplitude transmission across one face, sqrt(1 - |Gamma|^2) [1].
      attenuation_per_m: field attenuation alpha inside the material [1/m] (inf: opaque).
      diffuse_fraction: share of the reflected power scattered diffusely [1].
    """

    name: str
    reflection_amplitude: float
    interface_transmission: float
    attenuation_per_m: float
    diffuse_fraction: float

    def slab_loss_db(self, thickness_m: float) -> float:
        """One-way power loss [dB] through a slab of ``thickness_m`` at normal incidence (two
        interfaces and the absorption between; internal reflections neglected)."""
        amp = self.interface_transmission**2 * np.exp(-self.attenuation_per_m * thickness_m)
        return float(-20 * np.log10(max(amp, 1e-30)))


DEFAULT_MATERIALS: tuple[Material, ...] = (
    Material("drywall", 2.73, 0.0, 0.0085, 0.9395, 0.0003),  # P.2040 "plasterboard"
    Material("concrete", 5.24, 0.0, 0.0462, 0.7822, 0.002),
    Material("brick", 3.91, 0.0, 0.0238, 0.16, 0.003),
    Material("glass", 6.31, 0.0, 0.0036, 1.3394, 0.00005),
    Material("wood", 1.99, 0.0, 0.0047, 1.0718, 0.0004),
    Material("metal", 1.0, 0.0, 1e7, 0.0, 0.0002, conductor=True),
    # Upholstery over foam: mostly air, slightly lossy, rough (not in P.2040; chosen).
    Material("fabric", 1.6, 0.0, 0.005, 1.0, 0.004, source="chosen: foam and cloth"),
    # Skin-like tissue: eps ~ 35 - j 12 near 6 GHz and ~ 7 - j 10 at 77 GHz (Gabriel 1996);
    # fitted here to eta' = 80 f^-0.46, sigma = 0.65 f^1.1 S/m.
    Material("skin", 80.0, -0.46, 0.65, 1.1, 0.001, source="fit to Gabriel et al. 1996"),
)


@dataclass(frozen=True)
class MaterialTable:
    """An ordered set of materials; a material id is its index."""

    materials: tuple[Material, ...] = DEFAULT_MATERIALS

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.materials)

    def index(self, name: str) -> int:
        """The id of material ``name``.

        Raises:
          InputError: unknown material.
        """
        try:
            return self.names.index(name)
        except ValueError:
            raise InputError(f"unknown material {name!r}; known: {', '.join(self.names)}") from None

    def at(self, frequency_hz: float) -> tuple[BandProperties, ...]:
        """Every material's properties at ``frequency_hz``, in id order."""
        return tuple(m.at(frequency_hz) for m in self.materials)

    def to_dict(self, frequency_hz: float | None = None) -> list[dict]:
        out = []
        for m in self.materials:
            row = {
                "name": m.name,
                "eta_a": m.eta_a,
                "eta_b": m.eta_b,
                "sigma_c_s_per_m": m.sigma_c,
                "sigma_d": m.sigma_d,
                "roughness_m": m.roughness_m,
                "conductor": m.conductor,
                "source": m.source,
            }
            if frequency_hz is not None:
                b = m.at(frequency_hz)
                row |= {
                    "frequency_hz": frequency_hz,
                    "reflection_amplitude": b.reflection_amplitude,
                    "interface_transmission": b.interface_transmission,
                    "attenuation_per_m": b.attenuation_per_m
                    if np.isfinite(b.attenuation_per_m)
                    else None,
                    "diffuse_fraction": b.diffuse_fraction,
                }
            out.append(row)
        return out
