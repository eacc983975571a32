"""Independent numpy statements of the shading contract, for tests of either renderer."""

import numpy as np


def ggx_d(cos_m, alpha):
    c2 = cos_m**2
    return np.where(cos_m > 0, 1.0 / (np.pi * alpha**2 * ((1 - c2) / alpha**2 + c2) ** 2), 0.0)


def smith_g1(cos_v, alpha):
    tan2 = (1 - cos_v**2) / cos_v**2
    return 2.0 / (1.0 + np.sqrt(1.0 + alpha**2 * tan2))


def shade(material, n, to_eye, to_light, irradiance):
    """Radiance (..., 3) of a lit point: (albedo/pi + spec D G1 G1 / (4 cos_i cos_o)) cos_o E."""
    unit = lambda v: v / np.linalg.norm(v, axis=-1, keepdims=True)
    n, wi, wo = unit(n), unit(to_eye), unit(to_light)
    cos_i, cos_o = np.sum(n * wi, -1), np.sum(n * wo, -1)
    h = unit(wi + wo)
    cos_h = np.sum(n * h, -1)
    a = material.roughness
    spec = ggx_d(cos_h, a) * smith_g1(cos_i, a) * smith_g1(cos_o, a) / (4 * cos_i * cos_o)
    f = np.asarray(material.albedo) / np.pi + np.asarray(material.specular) * spec[..., None]
    value = f * cos_o[..., None] * np.asarray(irradiance)
    return np.where(((cos_i > 0) & (cos_o > 0))[..., None], value, 0.0)
