#pragma once
// A virtual plate bearing test (beyond the paper): a rigid circular plate (0.3 m) is pushed into
// the prepared bed's surface under load control, in load steps each held until the settlement
// has stopped, and the modulus M_E follows from the settlement increment between two load
// levels, M_E = D dp / ds (Swiss SN 670 317, the M_E of the Labiouse formula), so the formula
// can use the M_E of the very bed that is impacted. A load step that cannot be held (the plate
// keeps sinking at its largest speed: bearing failure) is reported as such.
#include <array>
#include <functional>
#include <string>
#include <vector>

#include "case_file.hpp"
#include "engine/state.hpp"

namespace dem::cases {

struct PlateTestSpec {
  // m: the standard's 0.3 m plate. It should span many grains (the standard assumes grains much
  // smaller than the plate); on the large bed (mean grain diameter 0.09 m) 0.3 m spans ~3 and the
  // M_E it gives is a property of the few grains under it: a larger plate (study key
  // labiouse.plate_diameter) measures the bed.
  double diameter = 0.3;
  std::vector<double> loads_kN_m2{10, 50, 100, 150, 200, 250};  // the first one seats the plate
  double me_from = 150, me_to = 250;  // kN/m^2: the load interval M_E is taken over
  double max_speed = 0.05;            // m/s: the servo's largest plate speed
  double tolerance = 0.05;     // the load is held when within this fraction of the target ...
  double hold_time = 0.05;     // s ... continuously for this long (settlement at rest)
  double max_step_time = 0.6;  // s per load step at most
  double damping = 0.2;        // local damping during the test (quasi-static; statics unaffected)
};

struct PlateTestResult {
  // (pressure kN/m^2, settlement m) at each step, the settlement from the plate's first contact
  std::vector<std::array<double, 2>> curve;
  double contact_s = 0;    // simulated time until first contact
  std::vector<bool> held;  // whether each step was held within the tolerance
  double me_kN_m2 = 0;
  double me_from = 0, me_to = 0;  // the interval used: the spec's, or if a load of it could not
                                  // be held (the plate punched in), the highest two consecutive
                                  // held steps above the seating load
  bool converged = true;          // every step held within the tolerance
  double simulated_s = 0, wall_s = 0;
};

PlateTestResult plate_bearing_test(const SimulationState& bed, const ContactModel& model, double x,
                                   double y, const PlateTestSpec& spec, int threads,
                                   const std::function<void(const std::string&)>& progress);

}  // namespace dem::cases
