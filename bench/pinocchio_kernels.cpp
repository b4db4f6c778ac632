// Pinocchio's numeric C++ (the pin wheel) behind the CasADi calling convention, so that bench/peers.py
// times it in the same process, on the same inputs, as the generated C:
//   int pin_<name>(const double** arg, double** res, void* iw, double* w, int mem)
// pin_load(path) loads a model saved with saveToBinary (and its joint damping D, which Pinocchio's
// aba and rnea leave out: the kernels add it, so that every peer computes the same quantity).
//   pin_aba(q, v, tau) -> ddq = ABA(q, v, tau − D v)     pin_crba(q) -> M (both triangles)
//   pin_rnea(q, v, a) -> RNEA(q, v, a) + D v             pin_nle(q, v) -> nle(q, v) + D v
//   pin_aba_derivatives(q, v, tau) -> ddq, with ∂ddq/∂q, ∂ddq/∂v, M⁻¹ (computeABADerivatives)
#include <pinocchio/multibody.hpp>
#include <pinocchio/serialization.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <memory>

namespace {
std::unique_ptr<pinocchio::Model> model;
std::unique_ptr<pinocchio::Data> data;
Eigen::VectorXd work;

typedef Eigen::Map<const Eigen::VectorXd> In;
typedef Eigen::Map<Eigen::VectorXd> Out;
}  // namespace

extern "C" {

int pin_load(const char* path) {
  model.reset(new pinocchio::Model());
  model->loadFromBinary(path);
  data.reset(new pinocchio::Data(*model));
  work.resize(model->nv);
  return model->nv;
}

int pin_aba(const double** arg, double** res, void*, double*, int) {
  const int n = model->nv;
  work = In(arg[2], n) - model->damping.cwiseProduct(In(arg[1], n));
  pinocchio::aba(*model, *data, In(arg[0], model->nq), In(arg[1], n), work);
  Out(res[0], n) = data->ddq;
  return 0;
}

int pin_crba(const double** arg, double** res, void*, double*, int) {
  const int n = model->nv;
  pinocchio::crba(*model, *data, In(arg[0], model->nq));
  data->M.triangularView<Eigen::StrictlyLower>() = data->M.transpose().triangularView<Eigen::StrictlyLower>();
  Eigen::Map<Eigen::MatrixXd>(res[0], n, n) = data->M;
  return 0;
}

int pin_rnea(const double** arg, double** res, void*, double*, int) {
  const int n = model->nv;
  pinocchio::rnea(*model, *data, In(arg[0], model->nq), In(arg[1], n), In(arg[2], n));
  Out(res[0], n) = data->tau + model->damping.cwiseProduct(In(arg[1], n));
  return 0;
}

int pin_nle(const double** arg, double** res, void*, double*, int) {
  const int n = model->nv;
  pinocchio::nonLinearEffects(*model, *data, In(arg[0], model->nq), In(arg[1], n));
  Out(res[0], n) = data->nle + model->damping.cwiseProduct(In(arg[1], n));
  return 0;
}

int pin_aba_derivatives(const double** arg, double** res, void*, double*, int) {
  const int n = model->nv;
  work = In(arg[2], n) - model->damping.cwiseProduct(In(arg[1], n));
  pinocchio::computeABADerivatives(*model, *data, In(arg[0], model->nq), In(arg[1], n), work);
  Out(res[0], n) = data->ddq;
  return 0;
}

}  // extern "C"
