"""Direct lighting under several projectors in one pass: one camera ray, one image per light.

The relighting renders the same head from the same camera under each of a few lights. Mitsuba's
``direct`` integrator would render it once per light, tracing the camera rays, the ambient
estimate and the film again each time. This integrator traces them once and shades the hit
under every projector of the scene, each projector's radiance written to its own film channels
(the first as the image, the others as AOVs ``light<k>.R/G/B``).

Per light, the estimator is Mitsuba's ``direct`` with every sample spent on that light:
- a projector is a delta light, so its term is exact at the shading point: BSDF x irradiance,
  shadowed by one ray towards it (``direct`` picks one emitter per sample, the projector half
  the time, and weights it by 2: the same mean, with more noise);
- the uniform ambient environment (if the scene has one) is estimated once per camera sample
  and added to every light's image: one environment sample and one BSDF sample, combined with
  the power heuristic, as ``direct`` does.
Each image is therefore an unbiased render of the head under that light plus the ambient; the
images share their camera samples and their ambient estimate (their noise is correlated).
"""

from __future__ import annotations

from .mitsuba_env import mitsuba


def channel_names(n_lights: int) -> list[str]:
    """The AOV channels of lights 1.. (light 0 is the film's RGB)."""
    return [f"light{k}.{c}" for k in range(1, n_lights) for c in "RGB"]


def multilight_integrator(projectors: list, ambient):
    """An integrator (``mi.SamplingIntegrator``) shading under each of ``projectors`` (the
    scene's projector emitters, in image order) plus the environment emitter ``ambient`` (or
    None). Render with ``mi.render(scene, integrator=...)``: channels 0-2 are light 0's RGB,
    3 the coverage, then 3 per further light (channel_names)."""
    import drjit as dr
    mi = mitsuba()

    def power_heuristic(a, b):
        w = dr.square(a) / (dr.square(a) + dr.square(b))
        return dr.select(dr.isfinite(w), w, 0.0)

    class MultiLight(mi.SamplingIntegrator):
        def __init__(self):
            super().__init__(mi.Properties())

        def aov_names(self):
            return channel_names(len(projectors))

        def sample(self, scene, sampler, ray, medium=None, active=True):
            si = scene.ray_intersect(ray, ray_flags=mi.RayFlags.All, coherent=True,
                                     active=active)
            hit = mi.Bool(active) & si.is_valid()
            bsdf = si.bsdf(ray)
            ctx = mi.BSDFContext()
            shading = []
            for light in projectors:                 # delta lights: exact at the hit
                ds, irradiance = light.sample_direction(si, mi.Point2f(0.5), hit)
                lit = hit & (ds.pdf != 0.0)
                lit &= ~scene.ray_test(si.spawn_ray_to(ds.p), lit)
                f = bsdf.eval(ctx, si, si.to_local(ds.d), lit)
                shading.append(dr.select(lit, f * irradiance, 0.0))
            if ambient is not None:
                La = mi.Color3f(0.0)
                ds, weight = ambient.sample_direction(si, sampler.next_2d(hit), hit)
                seen = hit & (ds.pdf != 0.0)
                seen &= ~scene.ray_test(si.spawn_ray_to(ds.p), seen)
                f, pdf_bsdf = bsdf.eval_pdf(ctx, si, si.to_local(ds.d), seen)
                La += dr.select(seen, f * weight * power_heuristic(ds.pdf, pdf_bsdf), 0.0)
                bs, bweight = bsdf.sample(ctx, si, sampler.next_1d(hit), sampler.next_2d(hit),
                                          hit)
                out = scene.ray_intersect(si.spawn_ray(si.to_world(bs.wo)), hit)
                escaped = hit & ~out.is_valid() & dr.any(bweight != 0.0)
                ds_b = mi.DirectionSample3f(scene, si=out, ref=si)
                pdf_env = ambient.pdf_direction(si, ds_b, escaped)
                Le = ambient.eval(out, escaped)
                La += dr.select(escaped, Le * bweight * power_heuristic(bs.pdf, pdf_env), 0.0)
                shading = [s + La for s in shading]
            aovs = [c for s in shading[1:] for c in (s[0], s[1], s[2])]
            return shading[0], hit, aovs

    return MultiLight()
