#include "checkpoint.hpp"

#include <cstring>
#include <fstream>
#include <type_traits>

#include "errors.hpp"
#include "files.hpp"

namespace dem {

namespace {

constexpr char kMagic[8] = {'D', 'E', 'M', 'C', 'K', 'P', 'T', '\n'};
constexpr std::size_t kHeader = 8 + 4 + 4 + 8 + 8;

class Writer {
 public:
  template <class T>
  void put(const T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    out_.append(reinterpret_cast<const char*>(&v), sizeof(T));
  }
  template <class V>
  void put_array(const V& a) {
    put<std::uint64_t>(a.size());
    if (!a.empty()) out_.append(reinterpret_cast<const char*>(a.data()), a.size() * sizeof(a[0]));
  }
  void put_string(std::string_view s) {
    put<std::uint64_t>(s.size());
    out_.append(s.data(), s.size());
  }
  std::string& bytes() { return out_; }

 private:
  std::string out_;
};

class Reader {
 public:
  Reader(std::string_view b, const std::string& source) : b_(b), source_(source) {}
  [[noreturn]] void fail(const std::string& what) const {
    throw Error("checkpoint " + source_ + ": " + what + " (at byte " +
                std::to_string(kHeader + pos_) + " while reading " + section_ + ")");
  }
  void section(const char* name) { section_ = name; }
  template <class T>
  T get() {
    static_assert(std::is_trivially_copyable_v<T>);
    if (b_.size() - pos_ < sizeof(T)) fail("truncated");
    T v;
    std::memcpy(&v, b_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }
  template <class V>
  void get_array(V& a) {
    using E = typename V::value_type;
    const auto n = get<std::uint64_t>();
    if (n > (b_.size() - pos_) / sizeof(E)) fail("an array length runs past the end");
    a.resize(std::size_t(n));
    if (n) std::memcpy(a.data(), b_.data() + pos_, std::size_t(n) * sizeof(E));
    pos_ += std::size_t(n) * sizeof(E);
  }
  std::string get_string() {
    const auto n = get<std::uint64_t>();
    if (n > b_.size() - pos_) fail("a text length runs past the end");
    std::string s(b_.substr(pos_, std::size_t(n)));
    pos_ += std::size_t(n);
    return s;
  }
  std::size_t count(std::size_t element_bytes) {  // a length prefix for a loop of records
    const auto n = get<std::uint64_t>();
    if (n > (b_.size() - pos_) / element_bytes) fail("a record count runs past the end");
    return std::size_t(n);
  }
  bool done() const { return pos_ == b_.size(); }

 private:
  std::string_view b_;
  std::string source_;
  std::size_t pos_ = 0;
  std::string section_ = "the header";
};

void put_vec3(Writer& w, const Vec3d& v) {
  w.put(v.x), w.put(v.y), w.put(v.z);
}
Vec3d get_vec3(Reader& r) {
  const double x = r.get<double>(), y = r.get<double>(), z = r.get<double>();
  return {x, y, z};
}

void put_config(Writer& w, const SimulationConfig& c) {
  put_vec3(w, c.domain.lower), put_vec3(w, c.domain.upper), put_vec3(w, c.gravity);
  for (double v : {c.time_step, c.skin, c.inner_skin, c.body_skin, c.local_damping,
                   c.time_step_safety, c.max_overlap_fraction})
    w.put(v);
  w.put<std::uint8_t>(c.allow_unstable_time_step);
  w.put<std::uint8_t>(c.stop_outside_domain);
  w.put<std::int32_t>(c.threads);
  w.put<std::uint8_t>(std::uint8_t(c.kernel));
  w.put<std::uint8_t>(std::uint8_t(c.ordering));
  w.put<std::int32_t>(c.materials);
  w.put<std::uint64_t>(c.particle_block), w.put<std::uint64_t>(0);  // 0: was the pair block
}

SimulationConfig get_config(Reader& r, std::uint32_t version) {
  SimulationConfig c;
  c.domain.lower = get_vec3(r), c.domain.upper = get_vec3(r), c.gravity = get_vec3(r);
  for (double* v : {&c.time_step, &c.skin, &c.inner_skin, &c.body_skin, &c.local_damping,
                    &c.time_step_safety, &c.max_overlap_fraction})
    *v = r.get<double>();
  c.allow_unstable_time_step = r.get<std::uint8_t>() != 0;
  if (version >= 3) c.stop_outside_domain = r.get<std::uint8_t>() != 0;
  c.threads = r.get<std::int32_t>();
  const auto kernel = r.get<std::uint8_t>(), ordering = r.get<std::uint8_t>();
  if (kernel > std::uint8_t(KernelKind::packed)) r.fail("unknown kernel kind");
  if (ordering > std::uint8_t(Ordering::none)) r.fail("unknown particle ordering");
  c.kernel = KernelKind(kernel), c.ordering = Ordering(ordering);
  c.materials = r.get<std::int32_t>();
  if (c.materials < 1 || c.materials > 256) r.fail("implausible number of materials");
  c.particle_block = r.get<std::uint64_t>();
  r.get<std::uint64_t>();  // the pair block of older builds: the kernel now runs per particle block
  if (c.threads < 1 || c.threads > 4096) c.threads = 1;
  return c;
}

void put_body(Writer& w, const LargeBody& b) {
  w.put(b.id);
  for (const Vec3d* v : {&b.position, &b.velocity, &b.spin, &b.contact_force, &b.contact_torque,
                         &b.force, &b.torque, &b.listed_at})
    put_vec3(w, *v);
  for (double v : {b.radius, b.mass, b.inertia, b.local_damping, b.sand_drift_at_listing}) w.put(v);
  w.put<std::int32_t>(b.material);
  w.put<std::uint8_t>(b.kinematic);
  w.put<std::int32_t>(b.sand_contacts);
  w.put<std::uint64_t>(b.wall_shear.size());
  for (const Vec3d& s : b.wall_shear) put_vec3(w, s);
  for (const Vec3d* v : {&b.sand_force, &b.wall_force, &b.body_force}) put_vec3(w, *v);  // v4
  w.put(b.sand_normal_sum);
  w.put<std::int32_t>(b.wall_contacts);
  w.put<std::uint8_t>(b.facet_stiffness);
  w.put<std::uint64_t>(b.pebbles.size());  // v7: a clump
  for (const Pebble& p : b.pebbles) put_vec3(w, p.offset), w.put(p.radius);
  for (const Quaternion* q : {&b.orientation, &b.listed_orientation})
    w.put(q->w), w.put(q->x), w.put(q->y), w.put(q->z);
  put_vec3(w, b.principal_inertia);
}

LargeBody get_body(Reader& r, std::uint32_t version) {
  LargeBody b;
  b.id = r.get<BodyId>();
  for (Vec3d* v : {&b.position, &b.velocity, &b.spin, &b.contact_force, &b.contact_torque, &b.force,
                   &b.torque, &b.listed_at})
    *v = get_vec3(r);
  for (double* v : {&b.radius, &b.mass, &b.inertia, &b.local_damping, &b.sand_drift_at_listing})
    *v = r.get<double>();
  b.material = r.get<std::int32_t>();
  b.kinematic = r.get<std::uint8_t>() != 0;
  b.sand_contacts = r.get<std::int32_t>();
  b.wall_shear.resize(r.count(3 * sizeof(double)));
  for (Vec3d& s : b.wall_shear) s = get_vec3(r);
  if (version >= 4) {
    for (Vec3d* v : {&b.sand_force, &b.wall_force, &b.body_force}) *v = get_vec3(r);
    b.sand_normal_sum = r.get<double>();
    b.wall_contacts = r.get<std::int32_t>();
    b.facet_stiffness = r.get<std::uint8_t>() != 0;
  } else {  // older files kept only the resultant
    b.sand_force = b.contact_force;
  }
  if (version >= 7) {
    b.pebbles.resize(r.count(4 * sizeof(double)));
    for (Pebble& p : b.pebbles) p.offset = get_vec3(r), p.radius = r.get<double>();
    for (Quaternion* q : {&b.orientation, &b.listed_orientation})
      q->w = r.get<double>(), q->x = r.get<double>(), q->y = r.get<double>(),
      q->z = r.get<double>();
    b.principal_inertia = get_vec3(r);
  }
  return b;
}

}  // namespace

std::uint64_t fnv1a64(std::string_view bytes) {
  std::uint64_t h = 1469598103934665603ull;
  for (const char c : bytes) {
    h ^= std::uint8_t(c);
    h *= 1099511628211ull;
  }
  return h;
}

// Records of format versions before 7 (no rolling resistance): the pair parameters without
// mu_r, the sand-sand histories without the rolling spring.
struct PairParamsV6 {
  StiffnessRule<double> stiffness;
  double friction, normal_beta, shear_beta, normal_gamma, shear_gamma;
};
struct CarriedShearV6 {
  std::uint32_t a, b;
  double sx, sy, sz;
};
static_assert(sizeof(PairParamsV6) == 72 && sizeof(CarriedShearV6) == 32);
static_assert(sizeof(PairParams) == 80 && sizeof(CarriedShear) == 56);

std::string encode_checkpoint(const SimulationState& st, std::string_view metadata) {
  Writer w;
  w.put_string(metadata);
  put_config(w, st.config);
  const int nm = st.table.materials();
  w.put<std::int32_t>(nm);
  for (int a = 0; a < nm; ++a)
    for (int b = 0; b < nm; ++b) w.put(st.table(a, b));
  const LawPolicy& law = st.table.law();
  w.put(std::uint8_t(law.normal)), w.put(std::uint8_t(law.friction)),
      w.put(std::uint8_t(law.frame));
  ParticleStore store = st.store;
  store.for_each_field([&](const auto& a) { w.put_array(a); });
  w.put(st.next_particle_id), w.put(st.next_body_id);
  w.put<std::uint64_t>(st.planes.size());
  for (const Plane& p : st.planes)
    put_vec3(w, p.point), put_vec3(w, p.normal), w.put<std::int32_t>(p.material), w.put(p.radius),
        put_vec3(w, p.velocity);
  w.put<std::uint64_t>(st.wall_reaction.size());
  for (const Vec3d& f : st.wall_reaction) put_vec3(w, f);
  w.put<std::uint64_t>(st.bodies.size());
  for (const LargeBody& b : st.bodies) put_body(w, b);
  w.put<std::uint64_t>(st.body_pair_shear.size());
  for (const auto& [ids, s] : st.body_pair_shear)
    w.put(ids.first), w.put(ids.second), put_vec3(w, s);
  w.put_array(st.pair_history);
  w.put<std::uint64_t>(st.wall_history.size());
  for (const WallShear& s : st.wall_history)
    w.put(s.particle), w.put(s.wall), put_vec3(w, s.shear), put_vec3(w, s.rolling);
  w.put<std::uint64_t>(st.body_history.size());
  for (const BodyShear& s : st.body_history)
    w.put(s.sand), w.put(s.body), w.put(s.pebble), put_vec3(w, s.shear), put_vec3(w, s.rolling);
  w.put(st.time);
  for (std::uint64_t v : {st.steps, st.rebuilds, st.body_list_rebuilds, st.prunes}) w.put(v);
  w.put<std::uint8_t>(st.pruning_active);
  w.put(st.steps_since_selection);

  const std::string& payload = w.bytes();
  std::string file(kMagic, sizeof kMagic);
  auto append = [&](const auto& v) { file.append(reinterpret_cast<const char*>(&v), sizeof v); };
  append(kCheckpointVersion);
  append(std::uint32_t(0));
  append(std::uint64_t(payload.size()));
  append(fnv1a64(payload));
  file += payload;
  return file;
}

Checkpoint decode_checkpoint(std::string_view bytes, const std::string& source,
                             bool verify_checksum) {
  auto fail = [&](const std::string& what) -> void {
    throw Error("checkpoint " + source + ": " + what);
  };
  if (bytes.size() < kHeader)
    fail("too short to be a checkpoint (" + std::to_string(bytes.size()) + " bytes)");
  if (std::memcmp(bytes.data(), kMagic, sizeof kMagic) != 0)
    fail("not a dem checkpoint (wrong magic bytes)");
  std::uint32_t version;
  std::uint64_t size, sum;
  std::memcpy(&version, bytes.data() + 8, 4);
  std::memcpy(&size, bytes.data() + 16, 8);
  std::memcpy(&sum, bytes.data() + 24, 8);
  if (version < kOldestCheckpointVersion || version > kCheckpointVersion)
    fail("format version " + std::to_string(version) + ", this build reads versions " +
         std::to_string(kOldestCheckpointVersion) + " to " + std::to_string(kCheckpointVersion));
  const std::string_view payload = bytes.substr(kHeader);
  if (payload.size() != size)
    fail("truncated or padded: the header announces " + std::to_string(size) +
         " payload bytes, the file has " + std::to_string(payload.size()));
  if (verify_checksum && fnv1a64(payload) != sum) fail("checksum mismatch (the file is corrupt)");

  Reader r(payload, source);
  Checkpoint cp;
  SimulationState& st = cp.state;
  r.section("the metadata");
  cp.metadata = r.get_string();
  r.section("the configuration");
  st.config = get_config(r, version);
  r.section("the contact table");
  const int nm = r.get<std::int32_t>();
  if (nm != st.config.materials) r.fail("contact table size does not match the materials");
  st.table = ContactTable(nm);
  for (int a = 0; a < nm; ++a)
    for (int b = 0; b < nm; ++b) {
      PairParams p;
      if (version >= 7) {
        p = r.get<PairParams>();
      } else {
        const auto old = r.get<PairParamsV6>();
        p = {old.stiffness,   old.friction, old.normal_beta, old.shear_beta, old.normal_gamma,
             old.shear_gamma, 0.0};
      }
      if (!(p.rolling_friction >= 0.0)) r.fail("a rolling friction is negative or not a number");
      if (b >= a) {
        try {
          st.table.set(a, b, p);
        } catch (const Error& e) {
          r.fail(e.what());
        }
      }
    }
  if (version >= 6) {
    r.section("the law's policy");
    const auto choice = [&](const char* what) {
      const auto v = r.get<std::uint8_t>();
      if (v > 1) r.fail(std::string("unknown ") + what + " " + std::to_string(v));
      return v;
    };
    LawPolicy law;
    law.normal = NormalForce(choice("normal-force rule"));
    law.friction = FrictionCap(choice("friction cap"));
    law.frame = SpringFrame(choice("spring-frame rule"));
    st.table.set_law(law);
  }
  r.section("the particles");
  st.store.for_each_field([&](auto& a) { r.get_array(a); });
  st.next_particle_id = r.get<ParticleId>();
  st.next_body_id = r.get<BodyId>();
  r.section("the walls");
  st.planes.resize(r.count((version >= 2 ? 10 : 6) * sizeof(double) + 4));
  for (Plane& p : st.planes) {
    p.point = get_vec3(r), p.normal = get_vec3(r), p.material = r.get<std::int32_t>();
    if (version >= 2) p.radius = r.get<double>(), p.velocity = get_vec3(r);
    if (!(p.radius >= 0.0)) r.fail("a wall has a negative radius");
  }
  st.wall_reaction.resize(r.count(3 * sizeof(double)));
  for (Vec3d& f : st.wall_reaction) f = get_vec3(r);
  r.section("the large bodies");
  st.bodies.resize(r.count(8 * 24 + 5 * 8 + 4 + 1 + 4 + 8));
  for (LargeBody& b : st.bodies) b = get_body(r, version);
  st.body_pair_shear.resize(r.count(2 * sizeof(BodyId) + 3 * sizeof(double)));
  for (auto& [ids, s] : st.body_pair_shear)
    ids.first = r.get<BodyId>(), ids.second = r.get<BodyId>(), s = get_vec3(r);
  r.section("the contact histories");
  if (version >= 7) {
    r.get_array(st.pair_history);
  } else {
    std::vector<CarriedShearV6> old;
    r.get_array(old);
    st.pair_history.resize(old.size());
    for (std::size_t k = 0; k < old.size(); ++k)
      st.pair_history[k] = {old[k].a, old[k].b, old[k].sx, old[k].sy, old[k].sz};
  }
  const bool rolling = version >= 7;  // (before: no rolling springs)
  st.wall_history.resize(r.count(4 + 2 + (rolling ? 48 : 24)));
  for (WallShear& s : st.wall_history) {
    s.particle = r.get<std::uint32_t>(), s.wall = r.get<std::uint16_t>(), s.shear = get_vec3(r);
    if (rolling) s.rolling = get_vec3(r);
  }
  st.body_history.resize(r.count(4 + 4 + (rolling ? 4 + 48 : 24)));
  for (BodyShear& s : st.body_history) {
    s.sand = r.get<std::uint32_t>(), s.body = r.get<std::uint32_t>();
    if (rolling) s.pebble = r.get<std::uint32_t>();
    s.shear = get_vec3(r);
    if (rolling) s.rolling = get_vec3(r);
  }
  if (version < 5)  // the body's index then
    for (BodyShear& s : st.body_history) {
      if (s.body >= st.bodies.size()) r.fail("a sand-body history entry names no body");
      s.body = st.bodies[s.body].id;
    }
  r.section("the counters");
  st.time = r.get<double>();
  for (std::uint64_t* v : {&st.steps, &st.rebuilds, &st.body_list_rebuilds, &st.prunes})
    *v = r.get<std::uint64_t>();
  st.pruning_active = r.get<std::uint8_t>() != 0;
  st.steps_since_selection = r.get<std::uint64_t>();
  if (!r.done()) r.fail("unexpected bytes after the last section");
  return cp;
}

void write_checkpoint(const std::string& path, const SimulationState& state,
                      std::string_view metadata) {
  write_file_atomically(path, encode_checkpoint(state, metadata));
}

Checkpoint read_checkpoint(const std::string& path) {
  return decode_checkpoint(read_file(path), path);
}

bool looks_like_checkpoint(const std::string& path) {
  const std::string ext = ".ckpt";
  if (path.size() > ext.size() && path.compare(path.size() - ext.size(), ext.size(), ext) == 0)
    return true;
  std::ifstream in(path, std::ios::binary);
  char head[sizeof kMagic] = {};
  in.read(head, sizeof head);
  return in.gcount() == std::streamsize(sizeof head) && std::memcmp(head, kMagic, sizeof head) == 0;
}

}  // namespace dem
