#include "vtk_output.hpp"

#include <cmath>
#include <cstdio>

namespace dem::cases {

namespace {
struct Point {
  Vec3d x, v;
  double r, dz;
  long id;
  int type;
};

std::vector<Point> selected(const Simulation& sim, const std::vector<double>& z0_by_id,
                            const SnapshotSelection& sel) {
  std::vector<Point> pts;
  const ParticleStore& s = sim.particles();
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (sel.cut && std::abs(s.y[i] - sel.y) >= sel.half_width) continue;
    const double z0 = s.id[i] < z0_by_id.size() ? z0_by_id[s.id[i]] : s.z[i];
    pts.push_back({s.position(i), s.velocity(i), s.radius[i], s.z[i] - z0, long(s.id[i]), 1});
  }
  for (const LargeBody& b : sim.bodies())  // a clump: its pebbles
    for (std::size_t k = 0; k < b.sphere_count(); ++k) {
      const BodySphere ball = b.sphere(k);
      pts.push_back({ball.position, ball.velocity, ball.radius, 0.0, long(b.id), 2});
    }
  return pts;
}
}  // namespace

std::string vtp_snapshot(const Simulation& sim, const std::vector<double>& z0_by_id,
                         const SnapshotSelection& sel) {
  const std::vector<Point> pts = selected(sim, z0_by_id, sel);
  std::string o;
  o.reserve(pts.size() * 160 + 1024);
  char line[256];
  std::snprintf(line, sizeof line,
                "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"0.1\" "
                "byte_order=\"LittleEndian\">\n<PolyData>\n<Piece NumberOfPoints=\"%zu\" "
                "NumberOfVerts=\"%zu\" NumberOfLines=\"0\" NumberOfStrips=\"0\" "
                "NumberOfPolys=\"0\">\n",
                pts.size(), pts.size());
  o += line;
  o += "<Points>\n<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n";
  for (const auto& p : pts) {
    std::snprintf(line, sizeof line, "%.7g %.7g %.7g\n", p.x.x, p.x.y, p.x.z);
    o += line;
  }
  o += "</DataArray>\n</Points>\n<PointData Scalars=\"displacement_z\">\n";
  o += "<DataArray type=\"Float64\" Name=\"radius\" format=\"ascii\">\n";
  for (const auto& p : pts) std::snprintf(line, sizeof line, "%.6g\n", p.r), o += line;
  o += "</DataArray>\n<DataArray type=\"Float64\" Name=\"velocity\" NumberOfComponents=\"3\" "
       "format=\"ascii\">\n";
  for (const auto& p : pts)
    std::snprintf(line, sizeof line, "%.6g %.6g %.6g\n", p.v.x, p.v.y, p.v.z), o += line;
  o += "</DataArray>\n<DataArray type=\"Float64\" Name=\"displacement_z\" format=\"ascii\">\n";
  for (const auto& p : pts) std::snprintf(line, sizeof line, "%.6g\n", p.dz), o += line;
  o += "</DataArray>\n<DataArray type=\"Int64\" Name=\"id\" format=\"ascii\">\n";
  for (const auto& p : pts) std::snprintf(line, sizeof line, "%ld\n", p.id), o += line;
  o += "</DataArray>\n<DataArray type=\"Int32\" Name=\"type\" format=\"ascii\">\n";
  for (const auto& p : pts) std::snprintf(line, sizeof line, "%d\n", p.type), o += line;
  o += "</DataArray>\n</PointData>\n<Verts>\n<DataArray type=\"Int64\" Name=\"connectivity\" "
       "format=\"ascii\">\n";
  for (std::size_t k = 0; k < pts.size(); ++k)
    std::snprintf(line, sizeof line, "%zu\n", k), o += line;
  o += "</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n";
  for (std::size_t k = 0; k < pts.size(); ++k)
    std::snprintf(line, sizeof line, "%zu\n", k + 1), o += line;
  o += "</DataArray>\n</Verts>\n</Piece>\n</PolyData>\n</VTKFile>\n";
  return o;
}

std::string cut_csv(const Simulation& sim, const std::vector<double>& z0_by_id,
                    const SnapshotSelection& sel) {
  std::string o = "x_m,z_m,radius_m,displacement_z_m,type\n";
  char line[160];
  for (const auto& p : selected(sim, z0_by_id, sel)) {
    std::snprintf(line, sizeof line, "%.6g,%.6g,%.5g,%.5g,%d\n", p.x.x, p.x.z, p.r, p.dz, p.type);
    o += line;
  }
  return o;
}

std::string pvd_collection(const std::vector<std::pair<double, std::string>>& files) {
  std::string o =
      "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" "
      "byte_order=\"LittleEndian\">\n<Collection>\n";
  char line[512];
  for (const auto& [t, f] : files) {
    std::snprintf(line, sizeof line,
                  "<DataSet timestep=\"%g\" group=\"\" part=\"0\" file=\"%s\"/>\n", t, f.c_str());
    o += line;
  }
  return o + "</Collection>\n</VTKFile>\n";
}

}  // namespace dem::cases
