// Procedural characters with known answers (tests, benchmarks, examples): a bending tube over
// a plane and a box with a closed cavity.
#pragma once

#include <vector>

#include "zhskin/runtime/character.hpp"

namespace zhskin {

// A two-bone bending tube above a ground plane. The tube is a closed, capped cylinder of
// radius r along +z from z = gap to z = gap + length; joint 0 "root" at the origin
// carries the lower half and the plane (rigid), joint 1 "bend" (child of root, at
// z_joint = gap + length/2) the upper half; weights blend smoothly (smoothstep) over
// |z - z_joint| < blend. Clip "bend": joint 1 rotates about +x from 0 to bend_degrees
// (linear in angle, clip_keys keys over duration seconds), so the upper half tips
// toward -y. The plane is a square of side plane_size at z = 0, normal +z (two
// triangles, 4 vertices), present when with_plane.
struct TubeParams {
  int segments = 24;  // vertices around the circumference (>= 3)
  int rings = 17;     // rings along the side (>= 3; odd puts a ring exactly at z_joint)
  double radius = 0.1;
  double length = 1.0;
  double gap = 0.05;   // distance from the plane to the bottom cap
  double blend = 0.1;  // half-width of the weight transition
  double bend_degrees = 90;
  int clip_keys = 10;
  double duration = 1.0;
  bool with_plane = true;
  double plane_size = 2.0;
};

// Vertex layout (documented so tests can pick vertices):
//   side rings: ring i at z = gap + length·i/(rings-1), segment s at φ = 2π s/segments,
//     position (r sin φ, r cos φ, z), radial normal (sin φ, cos φ, 0); index
//     i*segments + s. s = 0 is the +y side, s = segments/2 (even segments) the -y side.
//   bottom cap: centre then a rim ring (normal -z); top cap: centre then a rim (normal +z);
//   then the plane's 4 vertices (if any).
struct Tube {
  Character character;
  TubeParams params;
  int side_vertex(int ring, int segment) const { return ring * params.segments + segment; }
  int bottom_centre() const;  // faces the plane (normal -z)
  int top_centre() const;     // the tip: normal +z at rest; unoccluded at rest
  // Side vertex at the ring nearest z_joint on the -y side (the crook's inner side):
  // unoccluded at rest without the plane (straight tube is convex), occluded by the
  // upper half when bent.
  int crook_inner() const;
  // Side vertex on the +y side at the lower quarter of the tube: its hemisphere
  // (normal +y) is never reached by the tube in any pose of the clip; with the plane,
  // its downward directions hit the plane.
  int outer_lower() const;
  int first_plane_vertex() const;  // -1 without plane
};
Tube make_bending_tube(const TubeParams& p = {});

// A closed axis-aligned box of half-size outer_half with a closed cubic cavity of
// half-size inner_half inside (both centred at the origin), each face a grid of
// (subdivisions+1)² vertices with the flat face normal (outer faces point out, cavity
// faces point into the cavity). One joint, no clips: a static one-pose character.
// Every cavity vertex sees nothing (its whole hemisphere hits the cavity walls).
struct CavityBox {
  Character character;
  std::vector<int> cavity_vertices;  // vertices of the inner (cavity) surface
  std::vector<int> outer_vertices;   // vertices of the outer surface
};
CavityBox make_cavity_box(double outer_half = 1.0, double inner_half = 0.5, int subdivisions = 2);

// Characters of today's size from any character (src/runtime/subdivide.cpp): each level splits
// every triangle in four at its edge midpoints. The surface is the same (a flat split) and so
// are the shadows; only the vertex count grows (about 4x a level). Vertices 0..n-1 stay the
// input's, in order, so errors can be compared at the input's own vertices; a midpoint gets the
// mean position and normalised mean normal of its edge's ends, and their blended weights (0.5
// each, merged per bone, at most 4 influences kept, renormalised). Joints, bones and clips are
// unchanged. levels = 0 returns c.
Character subdivide(const Character& c, int levels);

}  // namespace zhskin
