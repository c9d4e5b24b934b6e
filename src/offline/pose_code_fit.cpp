// Pose code training helpers shared by the MLP and the kernel trainers (pose_code_fit.hpp).
#include "zhskin/offline/pose_code_fit.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>

#include "pose_code_support.hpp"
#include "zhskin/runtime/error.hpp"

namespace zhskin {

void set_input_standardisation(PoseCode& code, const Eigen::MatrixXf& X, double floor_ratio) {
  const Eigen::Index n = X.rows(), J = X.cols();
  code.shift.assign(J, 0.0f);
  code.scale.assign(J, 1.0f);
  std::vector<double> sd(J, 0.0);
  for (Eigen::Index j = 0; j < J; ++j) {
    const double mean = X.col(j).cast<double>().mean();
    sd[j] = n > 1 ? std::sqrt((X.col(j).cast<double>().array() - mean).square().sum() / double(n)) : 0.0;
    code.shift[j] = float(mean);
  }
  const double largest = J > 0 ? *std::max_element(sd.begin(), sd.end()) : 0.0;
  const double floor = std::max(floor_ratio * largest, 1e-12);
  for (Eigen::Index j = 0; j < J; ++j) code.scale[j] = float(1.0 / std::max(sd[j], floor));
}

Eigen::MatrixXf evaluate_codes(const PoseCode& code, const Eigen::MatrixXf& X) {
  if (X.cols() != code.inputs) fail("pose code: feature matrix has the wrong width");
  // Row-major copies so that each row is contiguous for PoseCode::evaluate.
  const Eigen::Matrix<float, -1, -1, Eigen::RowMajor> Xr = X;
  Eigen::Matrix<float, -1, -1, Eigen::RowMajor> out(X.rows(), code.outputs);
  tbb::parallel_for(Eigen::Index(0), X.rows(), Eigen::Index(64), [&](Eigen::Index r0) {
    std::vector<float> scratch;
    for (Eigen::Index r = r0; r < std::min(X.rows(), r0 + 64); ++r) code.evaluate(Xr.row(r).data(), out.row(r).data(), scratch);
  });
  return out;
}

}  // namespace zhskin
