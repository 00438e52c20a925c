#pragma once
// Large rigid spheres (the rock: ~17x a sand grain, up to 100x). They never enter the sand cell
// grid: each has its own candidate list of sand particles, found by querying the grid cells
// under its bounding box, with its own (larger) skin, rebuilt when the body or the sand has
// moved far enough. Body-wall and body-body contacts are few and evaluated directly.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <utility>
#include <vector>

#include "aligned.hpp"
#include "cell_grid.hpp"
#include "kernels/body_kernels.hpp"
#include "kernels/views.hpp"
#include "particle_store.hpp"
#include "rotation.hpp"
#include "walls.hpp"

namespace dem {

using BodyId = std::uint32_t;

struct Pebble {  // one sphere of a clump, in the body frame (the clump's principal axes)
  Vec3d offset;  // from the centre of mass, m
  double radius = 0.0;
};

struct BodySphere {  // one of a body's contact spheres, in space
  Vec3d position, velocity;
  double radius;
};

// A large body: one rigid sphere (the rock), or a rigid clump of pebbles (PFC's clump: a
// non-spherical rock) whose contacts are its pebbles', each by its own radius.
struct LargeBody {
  BodyId id = 0;
  Vec3d position, velocity, spin;
  double radius = 0, mass = 0, inertia = 0;
  int material = 0;
  bool kinematic = false;               // velocity prescribed: contacts do not move it
  double local_damping = 0.0;           // alpha of the local damping (the rock: 0)
  bool facet_stiffness = false;         // grains on it take the ball-wall rule (rbar = L = r)
  Vec3d contact_force, contact_torque;  // resultant of all contacts on it, last evaluation
  Vec3d force, torque;                  // total used by the integrator (gravity, damping)
  int sand_contacts = 0;                // sand grains touching it, last evaluation
  // The parts of contact_force, last evaluation: the sand's (the impact force of the spec), the
  // walls' and the other bodies'; and the sum of the magnitudes of the sand's normal forces.
  Vec3d sand_force, wall_force, body_force;
  double sand_normal_sum = 0.0;
  int wall_contacts = 0;          // walls touching it, last evaluation
  std::vector<Vec3d> wall_shear;  // shear history against each plane
  // skin bookkeeping
  Vec3d listed_at;
  double sand_drift_at_listing = 0.0;
  // A clump (pebbles not empty): `radius` is then its bounding radius (the farthest pebble
  // surface from the centre of mass), `inertia` its least principal moment; it turns with its
  // orientation and principal moments (body frame). wall_shear holds one spring per pebble and
  // wall (pebble-major).
  std::vector<Pebble> pebbles;
  Quaternion orientation;  // body frame -> space
  Vec3d principal_inertia;
  Quaternion listed_orientation;  // skin bookkeeping

  double inv_mass() const { return kinematic ? 0.0 : 1.0 / mass; }
  bool is_clump() const { return !pebbles.empty(); }
  std::size_t sphere_count() const { return is_clump() ? pebbles.size() : 1; }
  BodySphere sphere(std::size_t k) const {  // contact sphere k (0 for a single sphere)
    if (!is_clump()) return {position, velocity, radius};
    const Vec3d arm = rotate(orientation, pebbles[k].offset);
    return {position + arm, velocity + cross(spin, arm), pebbles[k].radius};
  }
  double lowest_point() const {  // z of the body's lowest surface point, m
    double z = position.z - radius;
    if (is_clump()) {
      z = INFINITY;
      for (std::size_t k = 0; k < pebbles.size(); ++k) {
        const BodySphere s = sphere(k);
        z = std::min(z, s.position.z - s.radius);
      }
    }
    return z;
  }
  // Far enough that its lists are stale: the farthest a contact sphere moved since the listing.
  double drift_since_listing() const {
    double d = std::sqrt(norm2(position - listed_at));
    if (is_clump()) d += angle_between(orientation, listed_orientation) * radius;
    return d;
  }
  void resize_wall_shear(std::size_t planes);  // (the springs of the walls kept stay)
};

struct BodyShear {  // a sand-body spring: the grain's index, the body's id (not its index)
  std::uint32_t sand;
  BodyId body;
  std::uint32_t pebble = 0;  // the clump's pebble (0 for a single sphere)
  Vec3d shear;
  Vec3d rolling{};  // the rolling spring (N m; zero without rolling resistance)
};

// Sand-body candidate entries, sorted by (sand index, contact sphere). A body has one contact
// sphere, a clump one per pebble; the spheres are numbered body by body (the bodies are kept in
// id order), so the sphere order is the (body id, pebble) order.
class BodyContacts {
 public:
  std::size_t size() const { return sand.size(); }
  // The springs, sorted by (sand, body id), the grains through new_of_old (empty: unchanged).
  std::vector<BodyShear> carry_history(const std::vector<std::uint32_t>& new_of_old,
                                       const std::vector<LargeBody>& bodies) const;
  // Drops the entries of body `index` and renumbers those after it (bodies.erase(index)).
  void remove_body(std::uint32_t index);
  // The grains within r + R + skin of a body, found in `grid`, binned where the grains were up
  // to binned_drift ago (the search reaches that much further).
  void build(const CellGrid& grid, const ParticleStore& s, double max_sand_radius,
             double binned_drift, const std::vector<LargeBody>& bodies, double skin,
             const std::vector<BodyShear>& history);
  // Returns the deepest contact (for the guard; partner: the body's id).
  DeepestOverlap compute(const SphereArrays& s, const std::vector<LargeBody>& bodies,
                         const ParamTable& t, double dt);
  void drop_rolling();  // every rolling spring zeroed (the table no longer resists rolling)
  // Adds the reactions on each body (entry order, deterministic).
  void add_reactions(std::vector<LargeBody>& bodies) const;
  std::size_t first_entry_of(std::uint32_t p) const;
  // Entry e's body (its index) and the body's contact sphere (its pebble; 0 for a sphere).
  std::uint32_t body_of(std::size_t e) const { return sphere_body_[body[e]]; }
  std::uint32_t pebble_of(std::size_t e) const { return sphere_pebble_[body[e]]; }

  std::vector<std::uint32_t> sand, body;  // body: the entry's contact sphere
  std::vector<double> shear_x, shear_y, shear_z;
  std::vector<double> force_x, force_y, force_z;     // on the sand grain
  std::vector<double> torque_x, torque_y, torque_z;  // on the sand grain
  std::vector<double> body_torque_x, body_torque_y, body_torque_z;
  std::vector<double> dissipated;  // J over the last step, with the energy ledger (else 0)
  std::vector<double> roll_x, roll_y, roll_z;  // rolling springs (zero without the term)
  std::vector<char> touching;
  std::vector<double> normal_magnitude;  // |Fn| of the contact, last evaluation

 private:
  // The contact spheres: their kinematics (compute()'s view of the bodies, reused), body index
  // and pebble, and each body's first sphere (CSR).
  void index_spheres(const std::vector<LargeBody>& bodies);       // at a build
  void refresh_kinematics(const std::vector<LargeBody>& bodies);  // every evaluation
  std::vector<BodyKinematics> kinematics_;
  std::vector<std::uint32_t> sphere_body_, sphere_pebble_, first_sphere_;
};

// Body-body shear history, keyed by the ids of the two bodies.
using BodyPairShear = std::map<std::pair<BodyId, BodyId>, Vec3d>;

}  // namespace dem
