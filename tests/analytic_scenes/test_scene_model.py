"""The scene model refuses bad values with messages naming field and value."""
import math

import pytest

from analytic_scenes.model import (AreaEmitter, Camera, Dielectric, Disk, Environment, Lambertian, Mixture,
                                   Mirror, Object, Phong, PointLight, Rectangle, RoughConductor, Scene,
                                   SceneError, Sphere)

BAD = [
    (lambda: Lambertian((0.5, 1.2, 0.1)), "Lambertian.albedo"),
    (lambda: Lambertian(-0.1), "Lambertian.albedo"),
    (lambda: Lambertian((0.5, math.nan, 0.1)), "Lambertian.albedo"),
    (lambda: Environment((-1.0, 1.0, 1.0)), "Environment.radiance"),
    (lambda: AreaEmitter((math.inf, 1, 1)), "AreaEmitter.radiance"),
    (lambda: Sphere((0, 0, 0), 0.0), "Sphere.radius"),
    (lambda: Sphere((0, 0, 0), -2.0), "Sphere.radius"),
    (lambda: Disk((0, 0, 0), (0, 0, 1), math.nan), "Disk.radius"),
    (lambda: Rectangle((0, 0, 0), (1, 0, 0), (2, 0, 0)), "degenerate"),
    (lambda: Rectangle((0, 0, 0), (0, 0, 0), (0, 1, 0)), "degenerate"),
    (lambda: Camera(fov=0.0), "Camera.fov"),
    (lambda: Camera(fov=180.0), "Camera.fov"),
    (lambda: Camera(width=0), "Camera.width"),
    (lambda: Camera(height=-3), "Camera.height"),
    (lambda: Camera(origin=(0, 0, 0), target=(0, 0, 0)), "Camera.target"),
    (lambda: Camera(up=(0, 0, -2)), "Camera.up"),
    (lambda: Mixture((Lambertian(), Mirror()), (0.7, 0.5)), "sum to <= 1"),
    (lambda: Mixture((Lambertian(),), (0.5, 0.5)), "Mixture.weights"),
    (lambda: Dielectric(0.0), "Dielectric.ior"),
    (lambda: Dielectric(-1.5), "Dielectric.ior"),
    (lambda: RoughConductor(0.0), "RoughConductor.alpha"),
    (lambda: Phong(exponent=-1), "Phong.exponent"),
    (lambda: PointLight((0, 0, 0), (1, -1, 1)), "PointLight.intensity"),
    (lambda: Object("sphere"), "Object.shape"),
    (lambda: Scene("camera"), "Scene.camera"),
]


@pytest.mark.parametrize("make,field", BAD, ids=[f for _, f in BAD])
def test_bad_values_are_refused_with_the_field_named(make, field):
    with pytest.raises(SceneError, match=field.replace(".", r"\.")):
        make()


def test_scenes_are_frozen_and_hashable():
    s = Scene(Camera(), (Object(Sphere(), Lambertian(0.5)),), Environment(1.0))
    with pytest.raises(Exception):
        s.camera = Camera()
    assert hash(s) == hash(Scene(Camera(), (Object(Sphere(), Lambertian(0.5)),), Environment(1.0)))


def test_scalar_albedo_broadcasts_to_rgb():
    assert Lambertian(0.3).albedo == (0.3, 0.3, 0.3)
