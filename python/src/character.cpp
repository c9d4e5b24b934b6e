// Characters, clips and poses (zhskin/runtime/character.hpp, import.hpp, sub_clip.hpp).
#include <cmath>

#include "bindings.hpp"
#include "zhskin/offline/import.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/sub_clip.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/procedural.hpp"

namespace zhskin::python {
namespace {

// A pose as a (J, 10) array: per joint translation (3), rotation quaternion x y z w (4, unit,
// the order of zhskin's files), scale (3).
constexpr py::ssize_t kPoseColumns = 10;

py::array_t<double> pose_array(const Pose& pose) {
  py::array_t<double> a({py::ssize_t(pose.size()), kPoseColumns});
  auto r = a.mutable_unchecked<2>();
  for (py::ssize_t j = 0; j < py::ssize_t(pose.size()); ++j) {
    const Transform& t = pose[j];
    const double v[kPoseColumns] = {t.translation.x(), t.translation.y(), t.translation.z(), t.rotation.x(),
                                    t.rotation.y(),    t.rotation.z(),    t.rotation.w(),    t.scale.x(),
                                    t.scale.y(),       t.scale.z()};
    for (py::ssize_t k = 0; k < kPoseColumns; ++k) r(j, k) = v[k];
  }
  return a;
}

Pose pose_from_array(const py::array_t<double, py::array::c_style | py::array::forcecast>& a) {
  if (a.ndim() != 2 || a.shape(1) != kPoseColumns)
    throw Error("Pose: expected a (joints, 10) array of translation, quaternion x y z w, scale");
  auto r = a.unchecked<2>();
  Pose pose(std::size_t(a.shape(0)));
  for (py::ssize_t j = 0; j < a.shape(0); ++j) {
    Transform& t = pose[j];
    t.translation = Eigen::Vector3d(r(j, 0), r(j, 1), r(j, 2));
    t.rotation = Quat(r(j, 6), r(j, 3), r(j, 4), r(j, 5));  // Eigen: w, x, y, z
    t.scale = Eigen::Vector3d(r(j, 7), r(j, 8), r(j, 9));
    const double n = t.rotation.norm();
    if (!(std::abs(n - 1) < 1e-3)) throw Error("Pose: joint " + std::to_string(j) + "'s quaternion is not unit");
  }
  return pose;
}

py::array_t<double> pose_columns(const Pose& pose, int first, int count) {
  const py::array_t<double> all = pose_array(pose);
  py::array_t<double> out({py::ssize_t(pose.size()), py::ssize_t(count)});
  auto r = all.unchecked<2>();
  auto w = out.mutable_unchecked<2>();
  for (py::ssize_t j = 0; j < py::ssize_t(pose.size()); ++j)
    for (int k = 0; k < count; ++k) w(j, k) = r(j, first + k);
  return out;
}

const Clip& clip_at(const Character& c, long index) {
  if (index < 0) index += long(c.clips.size());
  if (index < 0 || index >= long(c.clips.size()))
    throw py::index_error("clip index out of range (" + std::to_string(c.clips.size()) + " clips)");
  return c.clips[std::size_t(index)];
}

// Vec3f arrays are 3 packed floats each: a (count, 3) float32 view.
py::array vec3f_view(py::handle owner, const std::vector<Vec3f>& v) {
  static_assert(sizeof(Vec3f) == 3 * sizeof(float));
  return readonly_view(owner, v.empty() ? nullptr : v.front().data(), {py::ssize_t(v.size()), 3});
}

}  // namespace

void bind_character(py::module_& m) {
  py::class_<Clip>(m, "Clip", "An animation clip of a character (a copy: sample it with Character.sample_clip).")
      .def_readonly("name", &Clip::name)
      .def_readonly("duration", &Clip::duration, "seconds")
      .def_readonly("ticks_per_second", &Clip::ticks_per_second)
      .def_property_readonly("key_count", &Clip::key_count)
      .def("__repr__", [](const Clip& c) {
        return "<zhskin.Clip '" + c.name + "' " + std::to_string(c.duration) + " s, " + std::to_string(c.tracks.size()) +
               " tracks>";
      });

  py::class_<Pose>(m, "Pose",
                   "One local transform per joint. Pose(array) from a (joints, 10) array: translation, "
                   "quaternion x y z w (unit), scale; pose.array() gives it back.")
      .def(py::init(&pose_from_array), py::arg("array"))
      .def("__len__", [](const Pose& p) { return p.size(); })
      .def("array", &pose_array, "(joints, 10) float64: translation, quaternion x y z w, scale")
      .def_property_readonly("translations", [](const Pose& p) { return pose_columns(p, 0, 3); })
      .def_property_readonly("rotations", [](const Pose& p) { return pose_columns(p, 3, 4); }, "x y z w")
      .def_property_readonly("scales", [](const Pose& p) { return pose_columns(p, 7, 3); })
      .def("copy", [](const Pose& p) { return Pose(p); })
      .def("__repr__", [](const Pose& p) { return "<zhskin.Pose of " + std::to_string(p.size()) + " joints>"; });

  py::class_<Character>(m, "Character",
                        "A skinned, animated character: one welded mesh, its skeleton and its clips "
                        "(zhskin/runtime/character.hpp). Arrays are read-only views.")
      .def_readonly("name", &Character::name)
      .def_property_readonly("vertex_count", &Character::vertex_count)
      .def_property_readonly("triangle_count", &Character::triangle_count)
      .def_property_readonly("rest_positions", [](py::object self) {
        return vec3f_view(self, self.cast<const Character&>().rest_positions);
      }, "(V, 3) float32, character space, the bind pose")
      .def_property_readonly("rest_normals", [](py::object self) {
        return vec3f_view(self, self.cast<const Character&>().rest_normals);
      }, "(V, 3) float32")
      .def_property_readonly("triangles", [](py::object self) {
        const auto& t = self.cast<const Character&>().triangles;
        return readonly_view(self, t.data(), {py::ssize_t(t.size() / 3), 3});
      }, "(T, 3) uint32 vertex indices, counter-clockwise = front")
      .def_property_readonly("joints", [](const Character& c) {
        std::vector<std::string> names;
        for (const Joint& j : c.joints) names.push_back(j.name);
        return names;
      }, "joint names, parents first")
      .def_property_readonly("joint_parents", [](const Character& c) {
        std::vector<std::int32_t> parents;
        for (const Joint& j : c.joints) parents.push_back(j.parent);
        return adopt(std::move(parents), {py::ssize_t(c.joints.size())});
      }, "int32 parent index per joint (-1: a root)")
      .def_property_readonly("moving_joints", [](const Character& c) { return moving_joints(c); },
                             "joints whose rotation varies in the clips (the pose features' joints)")
      .def_property_readonly("clips", [](const Character& c) { return c.clips; }, "the clips (copies)")
      .def("clip", [](const Character& c, const std::string& name) { return c.clip(name); }, py::arg("name"))
      .def("sample_clip", [](const Character& c, const std::string& clip, double t) {
        return sample_clip(c, c.clip(clip), t);
      }, py::arg("clip"), py::arg("t"),
           "The pose at time t (seconds, clamped to the keys, not wrapped) of a clip given by name, index or Clip")
      .def("sample_clip", [](const Character& c, long clip, double t) { return sample_clip(c, clip_at(c, clip), t); },
           py::arg("clip"), py::arg("t"))
      .def("sample_clip", [](const Character& c, const Clip& clip, double t) { return sample_clip(c, clip, t); },
           py::arg("clip"), py::arg("t"))
      .def("rest_pose", [](const Character& c) { return rest_pose(c); })
      .def("subdivided", [](const Character& c, int levels) { return subdivide(c, levels); }, py::arg("levels"),
           "The same surface with each triangle split in four per level, weights blended (the scale tests' "
           "characters; the first vertices stay this character's)")
      .def("add_clip", [](Character& c, const std::string& spec) { return add_sub_clip(c, parse_sub_clip(spec)); },
           py::arg("spec"), "Appends the sub-clip NAME=CLIP:START-END (seconds, or ticks with t), as `--clip`")
      .def("save", [](const Character& c, const FilePath& path) {
        py::gil_scoped_release nogil;
        save_character(path, c);
      }, py::arg("path"), "Writes the runtime character file (.zhchar)")
      .def("__repr__", [](const Character& c) {
        return "<zhskin.Character '" + c.name + "': " + std::to_string(c.vertex_count()) + " vertices, " +
               std::to_string(c.joints.size()) + " joints, " + std::to_string(c.clips.size()) + " clips>";
      });

  const TubeParams tube;
  m.def("bending_tube", [](int segments, int rings, double radius, double length, double bend_degrees, int clip_keys,
                           double duration, bool with_plane) {
    return make_bending_tube({.segments = segments, .rings = rings, .radius = radius, .length = length,
                              .bend_degrees = bend_degrees, .clip_keys = clip_keys, .duration = duration,
                              .with_plane = with_plane})
        .character;
  }, py::kw_only(), py::arg("segments") = tube.segments, py::arg("rings") = tube.rings, py::arg("radius") = tube.radius,
        py::arg("length") = tube.length, py::arg("bend_degrees") = tube.bend_degrees,
        py::arg("clip_keys") = tube.clip_keys, py::arg("duration") = tube.duration,
        py::arg("with_plane") = tube.with_plane,
        "A procedural two-bone tube bending over a ground plane, clip 'bend' (make_bending_tube; tests, examples)");

  m.def("load_character", [](const FilePath& path, const std::vector<std::string>& clips) {
    py::gil_scoped_release nogil;
    Character c = load_any_character(path);
    add_sub_clips(c, clips);
    return c;
  }, py::arg("path"), py::arg("clips") = std::vector<std::string>{},
        "A character from any file assimp reads, or a .zhchar; clips: sub-clip specs NAME=CLIP:START-END "
        "appended (as `--clip`)");
}

}  // namespace zhskin::python
