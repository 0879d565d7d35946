"""Offscreen ego-camera rendering with pybullet (DIRECT mode): TinyRenderer (CPU) or EGL (GPU).

The static scene (road, markings, ground) is built once from the simulator's road geometry.
Vehicle bodies are pooled per vehicle model and reused as vehicles enter and leave the camera's
range, so a long run keeps a bounded number of pybullet bodies.
"""

from __future__ import annotations

import pkgutil
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from flowdet_plugin.types import CameraModel, EgoState, RoadGeometry, SimSnapshot, VehicleState
from renderers.camera import CameraRig, depth_from_buffer, gl_projection_matrix, gl_view_matrix
from renderers.ground_plane import GroundAndSky
from renderers.obj_files import write_obj
from renderers.quiet_pybullet import import_pybullet
from renderers.road_scene import marking_meshes, road_meshes
from renderers.textures import scene_textures, sky_image, write_texture
from renderers.vehicle_geometry import part_colour, role_meshes

PARKED_Z = -1000.0  # [m] where unused pooled bodies wait
MARKING_RGBA = (0.93, 0.93, 0.90, 1.0)
BEHIND_MARGIN = 15.0  # [m] vehicles this far behind the camera plane still get a body
MAX_IDLE_VEHICLES = 12  # parked vehicles kept for reuse; bodies = static + drawn + at most this

pybullet = import_pybullet()


class RendererUnavailable(RuntimeError):
    """The requested rendering backend cannot run on this machine."""


@dataclass(frozen=True, kw_only=True)
class Lighting:
    """Sun direction [deg] and shading coefficients (TinyRenderer's Phong model)."""

    sun_azimuth_deg: float = 40.0
    sun_elevation_deg: float = 50.0
    ambient: float = 0.6
    diffuse: float = 0.5
    specular: float = 0.05

    def direction(self) -> list[float]:
        """Unit vector towards the sun in the world frame (z up), from its azimuth and elevation."""
        az, el = np.radians(self.sun_azimuth_deg), np.radians(self.sun_elevation_deg)
        return [float(np.cos(el) * np.cos(az)), float(np.cos(el) * np.sin(az)), float(np.sin(el))]


@dataclass(kw_only=True)
class RenderOutput:
    """``rgb`` HxWx3 uint8, ``depth`` HxW float32 [m] (inf = sky), ``instance_ids`` HxW int32
    track id per pixel (-1 = not a vehicle), and the vehicles given bodies this frame."""

    rgb: np.ndarray
    depth: np.ndarray
    instance_ids: np.ndarray
    camera: CameraModel
    vehicles: tuple[VehicleState, ...]


class PybulletRenderer:
    """Renders a SimSnapshot from the ego camera. ``backend`` is 'tiny' or 'egl'."""

    def __init__(
        self, road: RoadGeometry, rig: CameraRig, lighting: Lighting = Lighting(), *, backend: str = "tiny"
    ) -> None:
        self.rig = rig
        self.lighting = lighting
        self.backend = backend
        self._client = pybullet.connect(pybullet.DIRECT)
        self._asset_dir = Path(tempfile.mkdtemp(prefix="flowdet-scene-"))
        self._max_body_id = -1  # highest pybullet body id in use (sizes the segmentation lookup)
        try:
            self._renderer_flag = self._select_backend(backend)
            self._build_static_scene(road)
        except Exception:
            self.close()
            raise
        self._shape_cache: dict[tuple, int] = {}
        self._free: dict[tuple, list[int]] = {}
        self._active: dict[int, tuple[list[int], tuple]] = {}  # track id -> (bodies, pool key)
        self._body_colour: dict[int, tuple] = {}  # paint colour last set on a body
        self._body_role: dict[int, str] = {}
        self._idle: list[tuple[tuple, list[int]]] = []  # parked (pool key, bodies), oldest first
        self._body_to_track = np.full(1, -1, dtype=np.int32)

    # --- setup --------------------------------------------------------------------------
    def _select_backend(self, backend: str) -> int:
        if backend == "tiny":
            return pybullet.ER_TINY_RENDERER
        if backend == "egl":
            loader = pkgutil.get_loader("eglRenderer")
            if loader is None:
                raise RendererUnavailable(
                    "renderer 'egl': pybullet's eglRenderer plugin is not installed; use --renderer tiny"
                )
            plugin = pybullet.loadPlugin(loader.get_filename(), "_eglRendererPlugin", physicsClientId=self._client)
            if plugin < 0:
                raise RendererUnavailable(
                    "renderer 'egl': no EGL device could be opened (needs a GPU driver with EGL); use --renderer tiny"
                )
            return pybullet.ER_BULLET_HARDWARE_OPENGL
        raise RendererUnavailable(f"unknown renderer backend {backend!r} (expected 'tiny' or 'egl')")

    def _mesh_body(self, mesh, rgba, texture: int | None) -> int:
        vertices, indices, uvs = mesh
        path = write_obj(self._asset_dir / f"road{len(self._static_bodies):04d}.obj", vertices, indices, uvs=uvs)
        shape = pybullet.createVisualShape(
            pybullet.GEOM_MESH, fileName=str(path), rgbaColor=list(rgba), physicsClientId=self._client
        )
        body = pybullet.createMultiBody(baseVisualShapeIndex=shape, physicsClientId=self._client)
        self._max_body_id = max(self._max_body_id, body)
        if texture is not None:
            pybullet.changeVisualShape(
                body, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1], physicsClientId=self._client
            )
        return body

    def _build_static_scene(self, road: RoadGeometry) -> None:
        textures = scene_textures()
        asphalt_path = write_texture(self._asset_dir, "asphalt", textures["asphalt"])
        asphalt = pybullet.loadTexture(str(asphalt_path), physicsClientId=self._client)
        camera = self.rig.camera_model(EgoState(x=0.0, y=0.0, speed=0.0, yaw=0.0))
        sky = sky_image(camera.width, camera.height, camera.fy, cy=camera.cy, pitch_deg=self.rig.pitch_deg)
        sun = self.lighting.direction()[2]
        shade = min(1.0, self.lighting.ambient + self.lighting.diffuse * max(0.0, sun))
        self._background = GroundAndSky(camera, textures["grass"], sky, shade=shade)
        self._static_bodies = []
        for mesh in road_meshes(road):
            self._static_bodies.append(self._mesh_body(mesh, (1, 1, 1, 1), asphalt))
        for mesh in marking_meshes(road):
            self._static_bodies.append(self._mesh_body(mesh, MARKING_RGBA, None))

    # --- vehicle pool -------------------------------------------------------------------
    @staticmethod
    def _pool_key(v: VehicleState) -> tuple:
        return (v.category, v.length, v.width, v.height)

    def _role_shapes(self, key: tuple) -> list[tuple[str, int]]:
        """(colour role, visual shape) per body of a vehicle model: one OBJ mesh per role."""
        if key not in self._shape_cache:
            shapes = []
            category, length, width, height = key
            for role, (vertices, triangles) in role_meshes(category, length, width, height=height).items():
                path = write_obj(
                    self._asset_dir / f"vehicle{len(self._shape_cache):02d}_{role}.obj", vertices, triangles
                )
                shapes.append(
                    (
                        role,
                        pybullet.createVisualShape(
                            pybullet.GEOM_MESH, fileName=str(path), physicsClientId=self._client
                        ),
                    )
                )
            self._shape_cache[key] = shapes
        return self._shape_cache[key]

    def _acquire(self, vehicle: VehicleState) -> list[int]:
        key = self._pool_key(vehicle)
        free = self._free.setdefault(key, [])
        if free:
            bodies = free.pop()
            self._idle.remove((key, bodies))
        else:
            bodies = []
            for role, shape in self._role_shapes(key):
                body = pybullet.createMultiBody(
                    baseVisualShapeIndex=shape, basePosition=[0, 0, PARKED_Z], physicsClientId=self._client
                )
                rgba = [*part_colour(role, vehicle.colour), 1.0]
                pybullet.changeVisualShape(body, -1, rgbaColor=rgba, physicsClientId=self._client)
                self._body_role[body] = role
                self._max_body_id = max(self._max_body_id, body)
                bodies.append(body)
        for body in bodies:
            if self._body_role[body] == "paint" and self._body_colour.get(body) != vehicle.colour:
                pybullet.changeVisualShape(body, -1, rgbaColor=[*vehicle.colour, 1.0], physicsClientId=self._client)
                self._body_colour[body] = vehicle.colour
        self._active[vehicle.track_id] = (bodies, key)
        return bodies

    def _release(self, track_id: int) -> None:
        """Park a vehicle's bodies for reuse; beyond MAX_IDLE_VEHICLES parked, remove the oldest."""
        bodies, key = self._active.pop(track_id)
        for body in bodies:
            pybullet.resetBasePositionAndOrientation(body, [0, 0, PARKED_Z], [0, 0, 0, 1], physicsClientId=self._client)
        self._free[key].append(bodies)
        self._idle.append((key, bodies))
        if len(self._idle) > MAX_IDLE_VEHICLES:
            oldest_key, oldest = self._idle.pop(0)
            self._free[oldest_key].remove(oldest)
            for body in oldest:  # pybullet reuses the ids of removed bodies
                pybullet.removeBody(body, physicsClientId=self._client)
                self._body_role.pop(body, None)
                self._body_colour.pop(body, None)

    def vehicles_in_range(self, camera: CameraModel, vehicles) -> tuple[VehicleState, ...]:
        """Vehicles near enough to the camera (within the far plane, not far behind) to draw."""
        if not vehicles:
            return ()
        w2c = camera.world_to_camera
        centres = np.array([[v.x, v.y, v.height / 2] for v in vehicles])
        cam = centres @ w2c[:3, :3].T + w2c[:3, 3]
        dist = np.linalg.norm(cam, axis=1)
        keep = (cam[:, 2] > -BEHIND_MARGIN) & (dist < camera.far + BEHIND_MARGIN)
        return tuple(v for v, k in zip(vehicles, keep) if k)

    def _place_vehicles(self, vehicles: tuple[VehicleState, ...]) -> None:
        present = {v.track_id for v in vehicles}
        for track_id in [t for t in self._active if t not in present]:
            self._release(track_id)
        for v in vehicles:
            bodies = self._active[v.track_id][0] if v.track_id in self._active else self._acquire(v)
            quat = pybullet.getQuaternionFromEuler([0.0, 0.0, v.yaw])
            for body in bodies:
                pybullet.resetBasePositionAndOrientation(body, [v.x, v.y, 0.0], quat, physicsClientId=self._client)
        self._body_to_track = np.full(self._max_body_id + 2, -1, dtype=np.int32)
        for track_id, (bodies, _) in self._active.items():
            self._body_to_track[np.asarray(bodies) + 1] = track_id

    # --- rendering ----------------------------------------------------------------------
    def render(self, snapshot: SimSnapshot) -> RenderOutput:
        """Draw the ego camera's view of ``snapshot``."""
        camera = self.rig.camera_model(snapshot.ego)
        vehicles = self.vehicles_in_range(camera, snapshot.vehicles)
        self._place_vehicles(vehicles)
        light = self.lighting
        _, _, rgba, depth_buffer, seg = pybullet.getCameraImage(
            camera.width,
            camera.height,
            viewMatrix=gl_view_matrix(camera),
            projectionMatrix=gl_projection_matrix(camera),
            lightDirection=light.direction(),
            lightColor=[1.0, 1.0, 1.0],
            lightAmbientCoeff=light.ambient,
            lightDiffuseCoeff=light.diffuse,
            lightSpecularCoeff=light.specular,
            shadow=0,
            renderer=self._renderer_flag,
            physicsClientId=self._client,
        )
        shape = (camera.height, camera.width)
        rgb = cv2.cvtColor(np.asarray(rgba, dtype=np.uint8).reshape(*shape, 4), cv2.COLOR_RGBA2RGB)
        seg = np.asarray(seg, dtype=np.int64).reshape(shape)
        depth = depth_from_buffer(np.asarray(depth_buffer).reshape(shape), camera.near, camera.far)
        self._background.fill(rgb, depth, seg < 0, camera=camera)
        seg = np.clip(seg, -1, len(self._body_to_track) - 2)
        instance_ids = self._body_to_track[seg + 1]
        return RenderOutput(rgb=rgb, depth=depth, instance_ids=instance_ids, camera=camera, vehicles=vehicles)

    @property
    def body_count(self) -> int:
        """Number of pybullet bodies in the scene (static + pooled vehicles)."""
        return pybullet.getNumBodies(physicsClientId=self._client)

    def close(self) -> None:
        """Disconnects from pybullet and removes the scene's temporary mesh and texture files."""
        if self._client is not None and pybullet.isConnected(self._client):
            pybullet.disconnect(self._client)
        self._client = None
        shutil.rmtree(self._asset_dir, ignore_errors=True)

    def __enter__(self) -> PybulletRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
