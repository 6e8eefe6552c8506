// Example 04 (twin of python/examples/04_estimated_loop.py): example 02's 1 kHz rear-steer loop
// closed on measurements instead of the true state.
//
// The estimator and the controller's gains are designed in Python and reach this program as two
// generated C headers:
//
//   hitchdyn estimator --out hd_estimator_schedule.h --preset rear_loaded --hitch-angle \
//                      --states gyro_bias,acc_bias --speeds-kph 60:140:10
//   hitchdyn schedule  --out hd_schedule.h --preset rear_loaded --speeds-kph 60:140:10
//
// (the build runs them; see CMakeLists.txt). The first holds the filter's design points, its
// measurement channels and the vehicle it was designed for (the preset rear_loaded: its trailer's CG
// behind the axle; it snakes above about 114 km/h, and the loop runs at 120 km/h); the second the
// full-state gain schedule of that vehicle. Each millisecond the sensors (hitchdyn::Sensors, the
// default error models: gyro, accelerometer, rear-steer position, speed and front steer, plus the hitch-angle sensor at 100 Hz
// with one sample of latency) measure the plant; the estimator (hitchdyn::Estimator, started from a
// zero estimate) turns the measurements into a state estimate; the controller ticks on the estimate;
// the nonlinear model advances by one RK4 step. The driver jerks the wheel: 1 deg of front steer for
// 0.5 s, which sets the trailer swinging (left alone it snakes, growing).
//
// Exit status 0 only if every sensor and estimator status is Ok or MeasurementRejected, every
// controller status Ok or CommandSaturated, and the swing is damped: |hitch angle| over the last 2 s
// (6 s after the steer) below 1e-3 rad. (The sensor noise keeps the command at its rate limit on
// most ticks, counted as saturated; on the true state the loop settles far below that.)
#include <cmath>
#include <cstdio>

#include <hitchdyn/controller.hpp>
#include <hitchdyn/estimator.hpp>
#include <hitchdyn/hitchdyn.hpp>
#include <hitchdyn/sensors.hpp>

#include "hd_estimator_schedule.h"
#include "hd_schedule.h"

namespace {

constexpr double kPi = 3.141592653589793;

// The header's record (row-major, zero-padded) as the core's design point.
void load_point(int i, hitchdyn::EstimatorPoint<>& q) noexcept {
  const hd_estimator_point& a = hd_estimator_schedule[i];
  q.u = a.u;
  for (int r = 0; r < HD_MAX_ESTIMATOR_STATES; ++r) {
    for (int c = 0; c < HD_MAX_ESTIMATOR_STATES; ++c) q.Ad(r, c) = a.Ad[r][c];
    for (int c = 0; c < 2; ++c) q.Bd(r, c) = a.Bd[r][c];
  }
  for (int r = 0; r < HD_MAX_ESTIMATOR_MEASUREMENTS; ++r) {
    for (int c = 0; c < HD_MAX_ESTIMATOR_STATES; ++c) q.C(r, c) = a.C[r][c];
    for (int c = 0; c < 2; ++c) q.D(r, c) = a.D[r][c];
    q.S_diag[r] = a.S_diag[r];
  }
  for (int s = 0; s < HD_ESTIMATOR_SUBSETS; ++s)
    for (int r = 0; r < HD_MAX_ESTIMATOR_MEASUREMENTS; ++r) {
      for (int c = 0; c < HD_MAX_ESTIMATOR_STATES; ++c) q.K[s](c, r) = a.K[s][c][r];
      for (int c = 0; c < HD_MAX_ESTIMATOR_MEASUREMENTS; ++c) q.Sinv[s](r, c) = a.Sinv[s][r][c];
    }
}

hitchdyn::Estimator<> estimator;  // ~100 KiB of design points: static storage, not the stack

}  // namespace

int main() {
  using namespace hitchdyn;
  const hd_params& hp = hd_estimator_schedule_params;
  Params<> p;
  p.m1 = hp.m1; p.Iz1 = hp.Iz1; p.a1 = hp.a1; p.b1 = hp.b1; p.c = hp.c; p.m2 = hp.m2; p.Iz2 = hp.Iz2;
  p.a2 = hp.a2; p.b2 = hp.b2; p.Cf = hp.Cf; p.Cr = hp.Cr; p.Ct = hp.Ct;
  const double u = 120.0 / 3.6;  // [m/s]
  const double Ts = HD_ESTIMATOR_SCHEDULE_TS;  // the filter's tick, the controller's [s]
  // the gain schedule: the paper's full-state scheme (eq. 12), designed in Python for the same vehicle
  // (on the true state, example 02's on-board LQR with Q = I, R = 0.1 would do; on these measurements
  // its high gains drive the command into its rate limit on nearly every tick and lose the trailer)
  GainPoint<> schedule[HD_SCHEDULE_N];
  for (int i = 0; i < HD_SCHEDULE_N; ++i) {
    schedule[i].u = hd_schedule[i].u;
    for (int j = 0; j < 4; ++j) schedule[i].Kx[j] = hd_schedule[i].Kx[j];
    for (int j = 0; j < 2; ++j) schedule[i].Kref[j] = hd_schedule[i].Kref[j];
    schedule[i].Kff = hd_schedule[i].Kff;
  }
  ControllerLimits<> lim;
  lim.Ts = Ts;
  lim.max_angle = 5.0 * kPi / 180;  // [rad]
  lim.max_rate = 0.5;               // [rad/s]
  Controller<> ctl;
  NonlinearModel<> plant;
  if (ctl.init(p, schedule, HD_SCHEDULE_N, lim) != Status::Ok || plant.init(p, u) != Status::Ok) return 1;
  // the sensors: the default channels, plus every channel the filter measures (the hitch angle)
  SensorConfig<> cfg = SensorConfig<>::defaults();
  cfg.Ts = Ts;
  cfg.seed = 1;
  for (int j = 0; j < HD_ESTIMATOR_SCHEDULE_MEASUREMENTS; ++j) cfg.spec[hd_estimator_schedule_channels[j]].enabled = true;
  Sensors<> sens;
  EstimatorCheck ec;
  EstimatorOptions<> opt;
  for (int j = 0; j < kMaxEstimatorMeasurements; ++j) opt.gate[j] = hd_estimator_schedule_gate[j];
  if (sens.init(cfg) != Status::Ok) return 1;
  const Status se = estimator.init_from(load_point, HD_ESTIMATOR_SCHEDULE_N, HD_ESTIMATOR_SCHEDULE_STATES,
                                        HD_ESTIMATOR_SCHEDULE_MEASUREMENTS, opt, &ec);
  if (se != Status::Ok) {
    std::printf("estimator: %s (index %d, item %d)\n", status_message(se), ec.index, static_cast<int>(ec.which));
    return 1;
  }
  State<> x;
  x.setZero();  // straight ahead at speed; the estimator starts from zero too
  double held[kNumSensors];  // the last sample of every channel (at the start: the true values)
  SensorTruth<> truth;
  truth.x = x;
  truth.u = u;
  sensor_truth_values(truth, cfg.acc_x, cfg.acc_y, held);
  const int kF = static_cast<int>(SensorChannel::FrontSteer), kRs = static_cast<int>(SensorChannel::RearSteer),
            kU = static_cast<int>(SensorChannel::Speed);
  double peak_late = 0.0, dr = 0.0, se_theta = 0.0;
  int saturated = 0, rejected = 0;
  const int n_ticks = 8000;  // 8 s
  for (int k = 0; k < n_ticks; ++k) {
    const double df = (k >= 500 && k < 1000) ? 1.0 * kPi / 180 : 0.0;  // the driver's front steer [rad]
    // measure: the true state, its rate at the applied steer, the speed and the steers
    truth.x = x;
    truth.delta_f = df;
    truth.delta_r = dr;
    if (plant.derivatives(x, Input<>(df, dr, 0.0), truth.xdot) != Status::Ok) return 1;
    std::uint32_t valid = 0;
    Status s = sens.sample(truth, held, valid);
    if (s != Status::Ok) {
      std::printf("tick %d, sensors: %s\n", k, status_message(s));
      return 1;
    }
    // estimate: the filter's channels, their valid bits, the measured steers and speed
    double y[HD_MAX_ESTIMATOR_MEASUREMENTS], xh[kMaxEstimatorStates];
    std::uint32_t v = 0;
    for (int j = 0; j < HD_ESTIMATOR_SCHEDULE_MEASUREMENTS; ++j) {
      y[j] = held[hd_estimator_schedule_channels[j]];
      v |= ((valid >> hd_estimator_schedule_channels[j]) & 1U) << j;
    }
    const double d[2] = {held[kF], held[kRs]};
    s = estimator.update(y, v, d, held[kU], xh);
    if (s == Status::MeasurementRejected) ++rejected;
    else if (s != Status::Ok) {
      std::printf("tick %d, estimator: %s\n", k, status_message(s));
      return 1;
    }
    se_theta += (xh[kTheta] - x[kTheta]) * (xh[kTheta] - x[kTheta]);
    // control on the estimate, with the measured front steer and speed
    const State<> xc(xh[0], xh[1], xh[2], xh[3]);
    s = ctl.tick(xc, held[kF], held[kU], dr);
    if (s == Status::CommandSaturated) ++saturated;
    else if (s != Status::Ok) {
      std::printf("tick %d, controller: %s\n", k, status_message(s));
      return 1;
    }
    State<> xn;
    if (rk4_step(plant, x, Input<>(df, dr, 0.0), Ts, xn) != Status::Ok) return 1;
    x = xn;
    if (k >= n_ticks - 2000) peak_late = std::fmax(peak_late, std::abs(x[kTheta]));
  }
  const double rms_theta = std::sqrt(se_theta / n_ticks);
  std::printf("1 kHz loop on measurements at %.0f km/h (%d estimator states, %d measurements): |hitch angle| over "
              "the last 2 s <= %.2e deg, RMS hitch-angle estimation error %.2e deg (%d ticks saturated, %d with a "
              "measurement rejected)\n", u * 3.6, HD_ESTIMATOR_SCHEDULE_STATES, HD_ESTIMATOR_SCHEDULE_MEASUREMENTS,
              peak_late * 180.0 / kPi, rms_theta * 180.0 / kPi, saturated, rejected);
  return peak_late < 1e-3 ? 0 : 1;
}
