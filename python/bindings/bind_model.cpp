// Bindings: models, Jacobians, equilibria and simulation.
#include <limits>
#include <algorithm>
#include <vector>

#include <hitchdyn/equilibrium.hpp>
#include <hitchdyn/integrate.hpp>

#include "common.hpp"

namespace py = pybind11;
using namespace hitchdyn;
using namespace hitchdyn::py_bind;

namespace {

py::tuple linear_model_py(const Params<>& p, double u) {
  StateMatrix<> A;
  InputMatrix<> B;
  call_setup(u, [&](Check* c) { return linear_model(p, u, A, B, c); });
  return py::make_tuple(to_numpy(A), to_numpy(B));
}

py::tuple bicycle_model_py(const Params<>& p, double u) {
  Eigen::Matrix2d A, B;
  call_setup(u, [&](Check* c) { return bicycle_model(p, u, A, B, c); });
  return py::make_tuple(to_numpy(A), to_numpy(B));
}

py::array_t<double> derivatives_py(const Params<>& p, double u, const py::object& x, const py::object& delta,
                                   const std::string& model) {
  const State<> xs = as_state(x, "x");
  const Input<> ds = as_input(delta, "delta");
  return with_model(model_kind(model), p, u, [&](const auto& m) {
    State<> xd;
    const Status s = m.derivatives(xs, ds, xd);
    if (s != Status::Ok) raise_status(s, "derivatives");
    return to_numpy(xd);
  });
}

py::tuple linearize_py(const Params<>& p, double u, const py::object& x, const py::object& delta,
                       const std::string& model) {
  const State<> xs = as_state(x, "x");
  const Input<> ds = as_input(delta, "delta");
  return with_model(model_kind(model), p, u, [&](const auto& m) {
    StateMatrix<> A;
    InputMatrix<> B;
    const Status s = m.jacobians(xs, ds, A, B);
    if (s != Status::Ok) raise_status(s, "linearize");
    return py::make_tuple(to_numpy(A), to_numpy(B));
  });
}

py::dict forces_py(const Params<>& p, double u, const py::object& x, const py::object& delta, const std::string& model) {
  const State<> xs = as_state(x, "x");
  const Input<> ds = as_input(delta, "delta");
  return with_model(model_kind(model), p, u, [&](const auto& m) {
    Forces<> f;
    const Status s = m.forces(xs, ds, f);
    if (s != Status::Ok) raise_status(s, "forces");
    py::dict d;
    d["alpha_f"] = f.alpha_f; d["alpha_r"] = f.alpha_r; d["alpha_t"] = f.alpha_t;
    d["Fyf"] = f.Fyf; d["Fyr"] = f.Fyr; d["Fyt"] = f.Fyt;
    d["Fxh"] = f.Fxh; d["Fyh"] = f.Fyh; d["ay"] = f.ay;
    return d;
  });
}

py::array_t<double> equilibrium_py(const Params<>& p, double u, const py::object& delta, const std::string& model) {
  const Input<> ds = as_input(delta, "delta");
  return with_model(model_kind(model), p, u, [&](const auto& m) {
    State<> x;
    EquilibriumInfo info;
    Status s;
    {
      py::gil_scoped_release nogil;
      s = equilibrium(m, ds, x, &info);
    }
    if (s == Status::NoEquilibrium) {
      const Input<> fold = info.s_fold * ds;
      raise_no_equilibrium("no equilibrium on the physical branch for delta = [" + num(ds[0]) + ", " + num(ds[1]) +
                            ", " + num(ds[2]) + "] rad at u = " + num(u) + " m/s: the branch folds at about " +
                            num(info.s_fold) + " of this steer, delta = [" + num(fold[0]) + ", " + num(fold[1]) +
                            ", " + num(fold[2]) + "] rad (steady lateral acceleration beyond the model's limit)",
                           info.s_fold);
    }
    if (s == Status::HitchAngleLimit)  // the branch ends at the limit, not at a fold: s_fold unknown
      raise_no_equilibrium("no equilibrium within the hitch-angle limit for this steer: the physical branch passes "
                           "|theta| = 85 deg at " + num(info.s_reached) + " of the steer",
                           std::numeric_limits<double>::quiet_NaN());
    if (s != Status::Ok) raise_status(s, "equilibrium");
    return to_numpy(x);
  });
}

py::dict simulate_py(const Params<>& p, double u, const py::object& x0, const py::object& t, const py::object& delta,
                     const std::string& model, double theta_limit, const py::object& pose0, bool forces) {
  const State<> xs = as_state(x0, "x0");
  const Array ta = as_array(t, "t", {-1});
  const py::ssize_t n = ta.shape(0);
  if (n < 2) throw py::value_error("t must hold at least 2 samples, got " + std::to_string(n));
  // delta (N, 3), or (3,) held over the run
  Array da = real_array(delta, "delta");
  std::vector<double> held;
  if (da.ndim() == 1 && da.shape(0) == 3) {
    held.resize(static_cast<std::size_t>(3 * n));
    for (py::ssize_t k = 0; k < n; ++k) std::copy(da.data(), da.data() + 3, held.begin() + 3 * k);
  }
  if (held.empty()) da = as_array(delta, "delta", {n, 3});
  else as_array(delta, "delta", {3});  // its values finite (the bound is checked below)
  const double* dp = held.empty() ? da.data() : held.data();
  const Array pa = as_array(pose0, "pose0", {3});
  if (!(theta_limit > 0.0 && theta_limit <= kMaxHitchAngle))
    throw py::value_error("theta_limit = " + num(theta_limit) + " rad is invalid: must be in (0, " + num(kMaxHitchAngle) + "] rad");
  const double* tp = ta.data();
  for (py::ssize_t k = 1; k < n; ++k)
    if (!(tp[k] > tp[k - 1]))
      throw py::value_error("t must be strictly increasing: t[" + std::to_string(k) + "] = " + num(tp[k]) +
                            " s <= t[" + std::to_string(k - 1) + "] = " + num(tp[k - 1]) + " s");
  for (py::ssize_t k = 0; k < (held.empty() ? 3 * n : 3); ++k)
    if (!(std::abs(dp[k]) < detail::kMaxSteer))
      throw py::value_error((held.empty() ? "delta[" + std::to_string(k / 3) + ", " + std::to_string(k % 3) + "]"
                                          : "delta[" + std::to_string(k) + "]") +
                            " = " + num(dp[k]) + " rad is invalid: |steer| must be < pi/2 rad");
  if (!(std::abs(xs[kTheta]) < theta_limit))
    throw py::value_error("x0[3] (theta) = " + num(xs[kTheta]) + " rad is at or beyond theta_limit = " + num(theta_limit) + " rad");
  py::array_t<double> X({n, py::ssize_t(4)});
  py::array_t<double> P({n, py::ssize_t(3)});
  py::array_t<double> Fo({forces ? n : py::ssize_t(0), py::ssize_t(9)});
  const Pose<> pose(pa.data()[0], pa.data()[1], pa.data()[2]);
  SimOptions<double> opt;
  opt.theta_limit = theta_limit;
  SimResult r = with_model(model_kind(model), p, u, [&](const auto& m) {
    double* xo = X.mutable_data();
    double* po = P.mutable_data();
    double* fo = forces ? Fo.mutable_data() : nullptr;
    py::gil_scoped_release nogil;
    return simulate(m, xs, pose, tp, static_cast<std::size_t>(n), dp, xo, po, fo, opt);
  });
  py::dict out;
  const auto rows = static_cast<py::ssize_t>(r.rows);
  py::slice keep(0, rows, 1);
  // the times as a copy (never a view of the caller's array); a crossing row is at t_stop
  py::array_t<double> To(rows);
  std::copy(tp, tp + rows, To.mutable_data());
  if (r.crossing_row && rows > 0) To.mutable_data()[rows - 1] = r.t_stop;
  out["t"] = To;
  out["x"] = X[keep];
  out["pose"] = P[keep];
  // the trailer's ground pose row by row (the core's trailer_pose)
  py::array_t<double> TP({rows, py::ssize_t(3)});
  {
    const double* po = P.data();
    const double* xo = X.data();
    double* o = TP.mutable_data();
    for (py::ssize_t k = 0; k < rows; ++k) {
      const Pose<> q = trailer_pose(p, Pose<>(po[3 * k], po[3 * k + 1], po[3 * k + 2]), xo[4 * k + kTheta]);
      for (int j = 0; j < 3; ++j) o[3 * k + j] = q[j];
    }
  }
  out["trailer_pose"] = TP;
  out["forces"] = forces ? py::object(Fo[keep]) : py::object(py::none());
  out["status"] = r.status;
  put_stop(out, r);
  return out;
}

// The trailer's ground pose along a run (the core's trailer_pose, row by row): pose (N, 3), theta (N,).
py::array_t<double> trailer_pose_py(const Params<>& p, const py::object& pose, const py::object& theta) {
  const Array pa = as_array(pose, "pose", {-1, 3});
  const py::ssize_t n = pa.shape(0);
  const Array ta = as_array(theta, "theta", {n});
  py::array_t<double> out({n, py::ssize_t(3)});
  double* o = out.mutable_data();
  for (py::ssize_t k = 0; k < n; ++k) {
    const double* v = pa.data() + 3 * k;
    const Pose<> q = trailer_pose(p, Pose<>(v[0], v[1], v[2]), ta.data()[k]);
    for (int j = 0; j < 3; ++j) o[3 * k + j] = q[j];
  }
  return out;
}

}  // namespace

py::float_ rk4_max_step_py(const py::object& A) {
  const Array a = as_array(A, "A", {-1, -1});
  if (a.shape(0) != a.shape(1) || a.shape(0) < 1)
    throw py::value_error("A must be a square matrix of at least 1 x 1, got shape (" + std::to_string(a.shape(0)) +
                          ", " + std::to_string(a.shape(1)) + ")");
  double h = 0.0;
  Status s;
  if (a.shape(0) == 4) {
    s = rk4_max_step(from_numpy<Eigen::Matrix4d>(a, "A", 4, 4), h);
  } else {  // any other square size: a dynamic-size path
    s = rk4_max_step<double, Eigen::Dynamic>(from_numpy<Eigen::MatrixXd>(a, "A", -1, -1), h);
  }
  if (s != Status::Ok) raise_status(s, "rk4_max_step");
  return py::float_(h);
}

void bind_model(py::module_& m) {
  m.def("rk4_max_step", &rk4_max_step_py, py::arg("A"),
        "Longest RK4 step [s] keeping every decaying mode of the square matrix A decaying.");
  m.def("linear_model", &linear_model_py, py::arg("params"), py::arg("u"),
        "Eq. (3): A (4, 4) and B (4, 3) of the linear model at speed u [m/s].");
  m.def("bicycle_model", &bicycle_model_py, py::arg("params"), py::arg("u"),
        "Eq. (4): A (2, 2) and B (2, 2) of the vehicle-only bicycle model, inputs [delta_f, delta_r].");
  m.def("derivatives", &derivatives_py, py::arg("params"), py::arg("u"), py::arg("x"), py::arg("delta"),
        py::arg("model") = "nonlinear", "x_dot of the chosen model at state x and steer delta.");
  m.def("linearize", &linearize_py, py::arg("params"), py::arg("u"), py::arg("x"), py::arg("delta"),
        py::arg("model") = "nonlinear", "Jacobians (J_xdot_x (4, 4), J_xdot_delta (4, 3)) at (x, delta).");
  m.def("forces", &forces_py, py::arg("params"), py::arg("u"), py::arg("x"), py::arg("delta"),
        py::arg("model") = "nonlinear", "Slip angles [rad], tyre and hitch forces [N] and lateral acceleration [m/s^2].");
  m.def("equilibrium", &equilibrium_py, py::arg("params"), py::arg("u"), py::arg("delta"),
        py::arg("model") = "nonlinear", "Steady state [v, r, 0, theta] on the physical branch.");
  m.def("trailer_pose", &trailer_pose_py, py::arg("params"), py::arg("pose"), py::arg("theta"),
        "Trailer CG ground position [m] and heading psi + theta [rad] from the vehicle pose (N, 3) and theta (N,).");
  m.def("simulate", &simulate_py, py::arg("params"), py::arg("u"), py::arg("x0"), py::arg("t"), py::arg("delta"),
        py::arg("model") = "nonlinear", py::arg("theta_limit") = kMaxHitchAngle,
        py::arg("pose0") = py::make_tuple(0.0, 0.0, 0.0), py::arg("forces") = true,
        "RK4 simulation on the grid t with zero-order-hold steer; GIL released.");
}
