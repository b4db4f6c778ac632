// The "cpin" route: Pinocchio's own algorithms instantiated on casadi::SX (the pin wheel's headers,
// the casadi wheel's library), saved as CasADi Functions for bench/cpin_peer.py to emit as C.
// usage: cpin_export model.bin OUTDIR   writes OUTDIR/{aba,crba}_{local,world}.casadi, {rnea,nle}.casadi
//   aba(q, v, tau) -> ddq      crba(q) -> M (both triangles), in either of Pinocchio's conventions
//   rnea(q, v, a) -> tau       nle(q, v) -> C(q, v) v + g(q)
#include <pinocchio/autodiff/casadi.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/serialization.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <cstdio>
#include <string>
#include <utility>

typedef casadi::SX SX;
typedef pinocchio::ModelTpl<SX> ADModel;
typedef ADModel::Data ADData;
typedef Eigen::Matrix<SX, Eigen::Dynamic, 1> ADVector;

static ADVector eigen_of(const casadi::SX& x) {
  ADVector out(x.size1());
  pinocchio::casadi::copy(x, out);
  return out;
}

template <class M>
static casadi::SX sx_of(const Eigen::MatrixBase<M>& x) {
  casadi::SX out(x.rows(), x.cols());
  pinocchio::casadi::copy(x, out);
  return out;
}

int main(int argc, char** argv) {
  if (argc != 3) { std::fprintf(stderr, "usage: %s model.bin OUTDIR\n", argv[0]); return 2; }
  pinocchio::Model model;
  model.loadFromBinary(argv[1]);
  const std::string dir = argv[2];
  ADModel ad_model = model.cast<SX>();
  ADData data(ad_model);
  SX q = SX::sym("q", model.nq), v = SX::sym("v", model.nv), u = SX::sym("u", model.nv);
  ADVector q_ad = eigen_of(q), v_ad = eigen_of(v), u_ad = eigen_of(u);

  const std::pair<const char*, pinocchio::Convention> conventions[] = {{"local", pinocchio::Convention::LOCAL},
                                                                        {"world", pinocchio::Convention::WORLD}};
  for (const auto& [name, convention] : conventions) {
    pinocchio::aba(ad_model, data, q_ad, v_ad, u_ad, convention);
    casadi::Function("cpin_aba", {q, v, u}, {sx_of(data.ddq)}).save(dir + "/aba_" + name + ".casadi");
    pinocchio::crba(ad_model, data, q_ad, convention);
    data.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose().triangularView<Eigen::StrictlyLower>();
    casadi::Function("cpin_crba", {q}, {sx_of(data.M)}).save(dir + "/crba_" + name + ".casadi");
  }

  pinocchio::rnea(ad_model, data, q_ad, v_ad, u_ad);
  casadi::Function("cpin_rnea", {q, v, u}, {sx_of(data.tau)}).save(dir + "/rnea.casadi");

  pinocchio::nonLinearEffects(ad_model, data, q_ad, v_ad);
  casadi::Function("cpin_nle", {q, v}, {sx_of(data.nle)}).save(dir + "/nle.casadi");
  return 0;
}
