// Spring-damper actuation model for Crocoddyl, compiled: the C++ twin of
// predictive_control.experiments.peers.crocoddyl_problem.PassiveSpringDamperActuation.
//
//   tau(x, u) = S u + A x + b        (Eq. (1): motors through S = H, springs and dampers
//                                     of the passive joints as the affine map A x + b)
//   dtau/dx = A = [-diag(k), -diag(c)],   dtau/du = S
//
// Valid when the configuration space is Euclidean (nq = nv), where the passive torque
// -k (q - q_rest) - c v is exactly affine in x = (q, v). Built on demand by
// native_actuation.py against the installed Crocoddyl; bound with Boost.Python as a
// subclass of crocoddyl.ActuationModelAbstract, so every Crocoddyl action model takes it.
#include <boost/python.hpp>
#include <crocoddyl/core/actuation-base.hpp>
#include <memory>
#include <stdexcept>
#include <string>

namespace bp = boost::python;

class SpringDamperActuation : public crocoddyl::ActuationModelAbstract {
 public:
  typedef crocoddyl::ActuationModelAbstract Base;
  typedef crocoddyl::ActuationDataAbstract Data;
  using Base::calc;
  using Base::calcDiff;

  SpringDamperActuation(std::shared_ptr<crocoddyl::StateAbstract> state, const Eigen::MatrixXd& S,
                        const Eigen::MatrixXd& S_pinv, const Eigen::MatrixXd& A,
                        const Eigen::VectorXd& b)
      : Base(state, static_cast<std::size_t>(S.cols())), S_(S), S_pinv_(S_pinv), A_(A), b_(b) {
    const Eigen::Index nv = static_cast<Eigen::Index>(state->get_nv());
    const Eigen::Index nx = static_cast<Eigen::Index>(state->get_nx());
    const Eigen::Index ndx = static_cast<Eigen::Index>(state->get_ndx());
    if (nx != ndx) {
      throw std::invalid_argument("SpringDamperActuation needs a Euclidean state (nq = nv)");
    }
    if (S_.rows() != nv || S_pinv_.rows() != S_.cols() || S_pinv_.cols() != nv ||
        A_.rows() != nv || A_.cols() != ndx || b_.size() != nv) {
      throw std::invalid_argument("SpringDamperActuation: S (nv, nu), S_pinv (nu, nv), A (nv, 2 nv), b (nv)");
    }
  }

  void calc(const std::shared_ptr<Data>& data, const Eigen::Ref<const Eigen::VectorXd>& x,
            const Eigen::Ref<const Eigen::VectorXd>& u) override {
    data->tau.noalias() = S_ * u;
    data->tau.noalias() += A_ * x;
    data->tau += b_;
  }

  void calcDiff(const std::shared_ptr<Data>& data, const Eigen::Ref<const Eigen::VectorXd>&,
                const Eigen::Ref<const Eigen::VectorXd>&) override {
    data->dtau_dx = A_;
    data->dtau_du = S_;
  }

  void commands(const std::shared_ptr<Data>& data, const Eigen::Ref<const Eigen::VectorXd>& x,
                const Eigen::Ref<const Eigen::VectorXd>& tau) override {
    data->u.noalias() = S_pinv_ * (tau - A_ * x - b_);
  }

  void torqueTransform(const std::shared_ptr<Data>& data, const Eigen::Ref<const Eigen::VectorXd>&,
                       const Eigen::Ref<const Eigen::VectorXd>&) override {
    data->Mtau = S_pinv_;
  }

  std::shared_ptr<crocoddyl::ActuationModelBase> cloneAsDouble() const override {
    return std::make_shared<SpringDamperActuation>(*this);
  }

  std::shared_ptr<crocoddyl::ActuationModelBase> cloneAsFloat() const override {
    throw std::runtime_error("SpringDamperActuation exists in double precision only");
  }

  std::shared_ptr<Data> createData() override {
    Base* self = this;
    std::shared_ptr<Data> data = std::allocate_shared<Data>(Eigen::aligned_allocator<Data>(), self);
    data->dtau_dx = A_;
    data->dtau_du = S_;
    return data;
  }

 private:
  Eigen::MatrixXd S_, S_pinv_, A_;
  Eigen::VectorXd b_;
};

BOOST_PYTHON_MODULE(MODULE_NAME) {
  bp::import("crocoddyl");  // registers ActuationModelAbstract, StateAbstract and Eigen
  bp::class_<SpringDamperActuation, bp::bases<crocoddyl::ActuationModelAbstract>,
             std::shared_ptr<SpringDamperActuation>, boost::noncopyable>(
      "SpringDamperActuation",
      "tau = S u + A x + b: motors through S, passive springs and dampers as A x + b.",
      bp::init<std::shared_ptr<crocoddyl::StateAbstract>, Eigen::MatrixXd, Eigen::MatrixXd,
               Eigen::MatrixXd, Eigen::VectorXd>(
          bp::args("self", "state", "S", "S_pinv", "A", "b")))
      // The base class's Python methods are bound to its Python wrapper: bind ours too.
      .def("createData", &SpringDamperActuation::createData, bp::args("self"))
      .def(
          "calc",
          +[](SpringDamperActuation& self, const std::shared_ptr<crocoddyl::ActuationDataAbstract>& data,
              const Eigen::VectorXd& x, const Eigen::VectorXd& u) { self.calc(data, x, u); },
          bp::args("self", "data", "x", "u"))
      .def(
          "calcDiff",
          +[](SpringDamperActuation& self, const std::shared_ptr<crocoddyl::ActuationDataAbstract>& data,
              const Eigen::VectorXd& x, const Eigen::VectorXd& u) { self.calcDiff(data, x, u); },
          bp::args("self", "data", "x", "u"));
}
