// Pinocchio's numeric C++ (from the pin wheel) timed on saved models: aba and computeABADerivatives.
// usage: pinocchio_harness CALLS REPEATS model.bin...   prints "<file> <aba_us> <abaderiv_us>" per model
// (median over REPEATS batches of CALLS calls each; inputs seeded with srand(1)).
#include <pinocchio/multibody.hpp>
#include <pinocchio/serialization.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

template <class F>
static double median_us(F&& f, int calls, int repeats) {
  std::vector<double> t;
  for (int r = 0; r < repeats; ++r) {
    auto start = std::chrono::steady_clock::now();
    for (int k = 0; k < calls; ++k) f(k);
    auto stop = std::chrono::steady_clock::now();
    t.push_back(std::chrono::duration<double, std::micro>(stop - start).count() / calls);
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

int main(int argc, char** argv) {
  if (argc < 4) { std::fprintf(stderr, "usage: %s CALLS REPEATS model.bin...\n", argv[0]); return 2; }
  const int calls = std::atoi(argv[1]), repeats = std::atoi(argv[2]);
  std::srand(1);
  for (int m = 3; m < argc; ++m) {
    pinocchio::Model model;
    model.loadFromBinary(argv[m]);
    pinocchio::Data data(model);
    const int samples = 64;
    std::vector<Eigen::VectorXd> q(samples), v(samples), tau(samples);
    for (int s = 0; s < samples; ++s) {
      q[s] = Eigen::VectorXd::Random(model.nq);
      v[s] = Eigen::VectorXd::Random(model.nv);
      tau[s] = Eigen::VectorXd::Random(model.nv);
    }
    double sink = 0;
    double t_aba = median_us([&](int k) {
      pinocchio::aba(model, data, q[k % samples], v[k % samples], tau[k % samples]);
      sink += data.ddq[0]; }, calls, repeats);
    double t_der = median_us([&](int k) {
      pinocchio::computeABADerivatives(model, data, q[k % samples], v[k % samples], tau[k % samples]);
      sink += data.ddq_dq(0, 0); }, calls, repeats);
    std::printf("%s %.4f %.4f %g\n", argv[m], t_aba, t_der, sink * 0.0);
  }
  return 0;
}
