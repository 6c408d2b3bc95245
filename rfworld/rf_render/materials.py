"""Radio materials: how strongly each surface reflects at the radar's band, and how diffusely."""

from __future__ import annotations

from dataclasses import dataclass

from rfworld.errors import InputError


@dataclass(frozen=True)
class Material:
    """Surface scattering at 5-8 GHz.

    Attributes:
      name: material name used by scene meshes.
      reflection_amplitude: |Gamma|, amplitude reflection coefficient at normal incidence [1].
      diffuse_fraction: share of the reflected power scattered diffusely (rough surface) [1].
    """

    name: str
    reflection_amplitude: float
    diffuse_fraction: float


DEFAULT_MATERIALS: tuple[Material, ...] = (
    # |Gamma| from the normal-incidence Fresnel coefficient with ITU-R P.2040 permittivities near 6 GHz.
    # Diffuse fractions: smooth at a 5 cm wavelength except rough masonry and soft furnishings.
    Material("drywall", 0.38, 0.05),
    Material("concrete", 0.52, 0.12),
    Material("brick", 0.45, 0.2),
    Material("glass", 0.46, 0.01),
    Material("wood", 0.33, 0.08),
    Material("metal", 0.98, 0.02),
    Material("fabric", 0.2, 0.5),
    Material("skin", 0.72, 0.1),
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

    def to_dict(self) -> list[dict]:
        return [
            {
                "name": m.name,
                "reflection_amplitude": m.reflection_amplitude,
                "diffuse_fraction": m.diffuse_fraction,
            }
            for m in self.materials
        ]
