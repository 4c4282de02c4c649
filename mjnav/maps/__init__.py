"""Maps of the world: the static world as a signed distance field (`field`), its numba lookups
(`kernels`)."""

from mjnav.maps.field import DistanceField, FieldArrays, static_field

__all__ = ["DistanceField", "FieldArrays", "static_field"]
