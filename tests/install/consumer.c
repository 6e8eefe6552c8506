/* Uses the installed C interface. */
#include <math.h>
#include <stdio.h>

#include <hitchdyn/hitchdyn_c.h>

int main(void) {
  const hd_params p = {1800, 3000, 1.25, 1.55, 2.6, 1200, 1900, 3.2, 0.35, 1.6e5, 1.8e5, 1.2e5};
  hd_model m;
  hd_check chk;
  if (hd_model_init(&m, HD_MODEL_NONLINEAR, &p, 25.0, &chk) != HD_OK) return 1;
  double x[4] = {0, 0, 0, 0}, xn[4];
  const double d[3] = {0.01, 0, 0};
  for (int k = 0; k < 1000; ++k) {
    if (hd_step(&m, x, d, 1e-3, xn) != HD_OK) return 1;
    for (int i = 0; i < 4; ++i) x[i] = xn[i];
  }
  printf("C consumer: r after 1 s = %.5f rad/s\n", x[1]);
  return isfinite(x[1]) && x[1] > 0 ? 0 : 1;
}
