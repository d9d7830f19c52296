"""glTF 2.0, Wavefront OBJ + MTL and PLY files -> Scene in gi-bench's frame (Z up, metres, triangles), via trimesh.

`read_mesh_file(path)` picks the reader by extension (.gltf, .glb, .obj, .ply). What is read, and how:

- Frame and units. glTF is +Y up and in metres by its specification; OBJ declares neither and is read the same way
  (Y up: what Blender, Maya and most exporters write); PLY declares neither and is read as Z up (scanners and
  most PLY writers). Y up goes to Z up by ``(x, y, z) -> (x, -z, y)``, a proper rotation (+90 degrees about X),
  so the winding and the front side survive. Every file is taken as metres; there is no option to change the up
  axis or the unit (re-export the file instead), and ``scene.metadata`` records ``source_up_axis`` and
  ``source_meters_per_unit`` (1.0).
- Geometry. trimesh triangulates polygons (OBJ, PLY) and triangle strips (glTF). glTF nodes are read from the
  default scene with their world transforms (``matrix`` or T·R·S, parents first; a mesh used by several nodes is
  one `Mesh` per node); a transform with a negative determinant reverses the winding, as the glTF specification
  says. Normals given in the file (glTF ``NORMAL``, OBJ ``vn``, PLY ``nx ny nz``) go through the inverse transpose
  and are made to agree with the winding (flipped, or the face unwelded with its flat normal, warned); without
  normals every face gets its flat normal. Points, lines, triangle fans (glTF) are skipped with a warning.
- Albedo (diffuse reflectance, linear Rec.709, clipped to [0, 1] with a warning naming the material):
  glTF ``pbrMetallicRoughness.baseColorFactor`` (linear) × ``baseColorTexture`` (sRGB-decoded, TEXCOORD_0, the
  sampler's wrap modes, ``KHR_texture_transform`` applied) × ``COLOR_0`` (linear); OBJ ``Kd`` (linear as
  written) × ``map_Kd`` (sRGB-decoded; Kd defaults to 1 when only map_Kd is given); PLY vertex colours (the
  mean of a face's three corners) or else face colours, integer colours (8 or 16 bit) sRGB-decoded and float
  colours taken as linear. A texture becomes ``Mesh.face_albedo``: per triangle, the mean of bilinear samples at
  its three corner UVs and its centroid UV; ``Material.albedo`` is then the factor × the texture mean. Nothing
  at all (a glTF primitive without material, an OBJ face without a known material, a PLY without colours):
  grey 0.5 Lambertian, warned (a glTF primitive without material but with ``COLOR_0`` takes its colours).
  ``baseColorFactor`` alpha is ignored (``alphaMode`` OPAQUE ignores it too).
- Glossiness. glTF ``roughnessFactor`` / ``metallicFactor`` (spec defaults 1 and 1) become
  `Material.roughness` / `Material.metallic`; a surface is Lambertian only for roughness 1 and metallic 0
  (`Material.is_glossy`); irradiance is still estimated on the others. ``metallicRoughnessTexture`` is reduced
  to its mean (warned). OBJ and PLY surfaces are Lambertian.
- Emission (`Material.emission`, emitted radiance in W·sr⁻¹·m⁻², the rule of UsdPreviewSurface
  ``emissiveColor``): glTF ``emissiveFactor`` × ``KHR_materials_emissive_strength.emissiveStrength`` (the core
  specification leaves the unit open; gi-bench reads the value as radiance, i.e. nits); an ``emissiveTexture``
  is reduced to its mean (warned). OBJ ``Ke``, read the same way.
- Lights (``KHR_lights_punctual``; glTF lights shine along their node's local −Z). Photometric values are
  taken 1:1 as gi-bench's radiometric RGB units (no 683 lm/W factor, the convention gi-bench uses for UsdLux
  too): candela as W·sr⁻¹, lux as W·m⁻², multiplied by the light's linear ``color``.
  A point light of intensity I cd becomes a sphere light of radius `POINT_LIGHT_RADIUS` (1 cm) with radiance
  ``L = I / (π r²)``, which has intensity ``L · π r² = I`` in every direction, so a surface at distance d that
  faces it receives exactly ``E = I / d²`` (a uniformly emitting sphere is a point source for every point that
  sees all of it). A spot light is read as that point light, with a warning: the scene model has no cone, so it
  also lights what lies outside its cone. A directional light of illuminance E lux becomes a normalized distant
  light whose ``irradiance()`` is E (rendered as Mitsuba's delta ``directional`` emitter). ``range`` is ignored
  (warned): lights fall off as 1/d².

Not read (each a warning ``"<element>: <what>"`` naming the node, mesh, material, light or animation; materials
collect theirs into one warning): glTF cameras, skins, morph targets, animations, alpha (``alphaMode`` MASK/BLEND),
``doubleSided`` (surfaces are one-sided: the front is the counter-clockwise side), normal and occlusion textures,
texture sets other than TEXCOORD_0, every other extension (transmission, clearcoat, sheen, specular, volume,
specular-glossiness, ...), sparse accessors, more than one scene (the default one is read); a file that
requires an extension gi-bench cannot read (e.g. meshopt compression) is refused. OBJ: ``Ks``, ``d``/``Tr``
(dissolve), ``Tf``, ``map_Ks``, ``bump``/``map_Bump``, ``norm``, ``disp``, ``Pr``/``Pm`` and every other MTL
statement except ``Ka``, ``map_Ka``, ``Ni``, ``illum`` and ``Ns`` (ignored silently: they change nothing on an
opaque Lambertian surface, and a warning about a non-black ``Ks`` covers ``Ns``); ``map_Kd`` options; vertex colours;
lines, points, free-form geometry; ``usemtl`` names no MTL defines. PLY: texture coordinates, alpha, elements
other than vertex and face, other properties.

Warnings are emitted as `MeshFileWarning` and collected in ``scene.metadata["reader_warnings"]``; a missing,
empty or corrupt file raises `UsageError` (one line). ``scene.metadata`` also names the source file and format and
maps each mesh to the element it came from (``mesh_elements``).
"""

from gi_bench.meshfiles.common import MeshFileWarning
from gi_bench.meshfiles.gltf import POINT_LIGHT_RADIUS
from gi_bench.meshfiles.reader import MESH_SUFFIXES, UP_AXIS, read_mesh_file

__all__ = ["MESH_SUFFIXES", "POINT_LIGHT_RADIUS", "UP_AXIS", "MeshFileWarning", "read_mesh_file"]
