// The MLP pose code (pose_code_fit.hpp): its objective and gradient, and Adam.
#include <tbb/parallel_for.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <numeric>

#include "pose_code_support.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/pose_code_fit.hpp"
#include "zhskin/offline/progress.hpp"

namespace zhskin {

template <class S>
S mlp_loss(const MlpNet<S>& net, const Eigen::Matrix<S, -1, -1>& Z, const Eigen::Matrix<S, -1, -1>& Y, MlpNet<S>* grad) {
  using Mat = Eigen::Matrix<S, -1, -1>;
  const std::size_t L = net.W.size();
  const S rows = S(Z.rows());
  std::vector<Mat> H(L + 1);  // H_0 = Z, H_{l+1} = tanh(H_l W_lᵀ + b_l), the last layer linear
  H[0] = Z;
  for (std::size_t l = 0; l < L; ++l) {
    Mat A = H[l] * net.W[l].transpose();
    A.rowwise() += net.b[l].transpose();
    H[l + 1] = l + 1 < L ? Mat(A.array().tanh()) : A;
  }
  const Mat D = H[L] - Y;
  const S loss = D.squaredNorm() / rows;
  if (grad) {
    grad->W.resize(L), grad->b.resize(L);
    Mat G = (S(2) / rows) * D;  // ∂loss/∂A_l, from the last layer down
    for (std::size_t l = L; l-- > 0;) {
      grad->W[l] = G.transpose() * H[l];
      grad->b[l] = G.colwise().sum().transpose();
      if (l > 0) G = (G * net.W[l]).cwiseProduct((S(1) - H[l].array().square()).matrix());
    }
  }
  return loss;
}
template float mlp_loss<float>(const MlpNet<float>&, const Eigen::MatrixXf&, const Eigen::MatrixXf&, MlpNet<float>*);
template double mlp_loss<double>(const MlpNet<double>&, const Eigen::MatrixXd&, const Eigen::MatrixXd&, MlpNet<double>*);

namespace {

using Net = MlpNet<float>;
constexpr int kChunks = 4;  // every minibatch gradient: the ordered sum of this many chunk gradients

// LeCun-normal weights (variance 1/in, for tanh), zero biases.
Net initial_net(int inputs, const std::vector<int>& hidden, int outputs, SplitMix& rng) {
  Net net;
  int in = inputs;
  std::vector<int> widths = hidden;
  widths.push_back(outputs);
  for (int out : widths) {
    Eigen::MatrixXf W(out, in);
    const double s = 1.0 / std::sqrt(double(in));
    for (Eigen::Index j = 0; j < W.cols(); ++j)
      for (Eigen::Index i = 0; i < W.rows(); ++i) W(i, j) = float(s * rng.normal());
    net.W.push_back(W);
    net.b.push_back(Eigen::VectorXf::Zero(out));
    in = out;
  }
  return net;
}

// Gradient of the loss on rows idx[0..B) of (Z, Y): kChunks chunk gradients, summed in order.
float batch_gradient(const Net& net, const Eigen::MatrixXf& Z, const Eigen::MatrixXf& Y, const int* idx, int B,
                     Net& grad) {
  std::vector<Net> part(kChunks);
  std::vector<float> loss(kChunks, 0.0f);
  tbb::parallel_for(0, kChunks, [&](int c) {
    const int r0 = B * c / kChunks, r1 = B * (c + 1) / kChunks;
    if (r1 <= r0) return;
    Eigen::MatrixXf z(r1 - r0, Z.cols()), y(r1 - r0, Y.cols());
    for (int r = r0; r < r1; ++r) z.row(r - r0) = Z.row(idx[r]), y.row(r - r0) = Y.row(idx[r]);
    loss[c] = mlp_loss(net, z, y, &part[c]) * float(r1 - r0) / float(B);
    for (auto& W : part[c].W) W *= float(r1 - r0) / float(B);
    for (auto& b : part[c].b) b *= float(r1 - r0) / float(B);
  });
  grad = part[0];
  float total = loss[0];
  for (int c = 1; c < kChunks; ++c) {
    if (part[c].W.empty()) continue;
    for (std::size_t l = 0; l < grad.W.size(); ++l) grad.W[l] += part[c].W[l], grad.b[l] += part[c].b[l];
    total += loss[c];
  }
  return total;
}

// One Adam(W) step on every weight and bias.
struct Adam {
  Net m, v;
  int t = 0;
  explicit Adam(const Net& like) : m(like), v(like) {
    for (auto& W : m.W) W.setZero();
    for (auto& b : m.b) b.setZero();
    v = m;
  }
  void step(Net& net, const Net& g, double rate, double decay) {
    ++t;
    const double c1 = 1 - std::pow(0.9, t), c2 = 1 - std::pow(0.999, t);
    auto update = [&](auto& p, auto& m1, auto& v1, const auto& gp, bool weights) {
      m1 = 0.9f * m1 + 0.1f * gp;
      v1 = 0.999f * v1 + 0.001f * gp.cwiseProduct(gp);
      const auto mh = m1.array() / float(c1);
      const auto vh = v1.array() / float(c2);
      if (weights) p *= float(1 - rate * decay);
      p.array() -= float(rate) * mh / (vh.sqrt() + 1e-8f);
    };
    for (std::size_t l = 0; l < net.W.size(); ++l) {
      update(net.W[l], m.W[l], v.W[l], g.W[l], true);
      update(net.b[l], m.b[l], v.b[l], g.b[l], false);
    }
  }
};

}  // namespace

PoseCode train_mlp(const Eigen::MatrixXf& X, const Eigen::MatrixXf& C, const MlpSettings& s, bool progress,
                   double* final_loss) {
  if (X.rows() != C.rows() || X.rows() < 2 || C.cols() < 1) fail("pose code: training data sizes disagree");
  if (s.steps < 1 || s.batch < 1 || s.hidden.empty() || !(s.learning_rate > 0))
    fail("pose code: bad MLP settings");
  PoseCode code;
  code.kind = PoseCode::Kind::mlp;
  code.inputs = int(X.cols());
  code.outputs = int(C.cols());
  set_input_standardisation(code, X);
  const Eigen::MatrixXf Z = standardised(code, X);
  const float scale = rms(C);
  code.out_scale.assign(code.outputs, scale);
  const Eigen::MatrixXf Y = C / scale;

  SplitMix rng(s.seed);
  Net net = initial_net(code.inputs, s.hidden, code.outputs, rng);
  Adam adam(net);
  const int n = int(X.rows()), B = std::min(s.batch, n);
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  int cursor = n;  // a fresh permutation at the start of every pass over the rows
  Net grad;
  Progress bar("train pose code (MLP)", std::size_t(s.steps), progress);
  for (int step = 0; step < s.steps; ++step) {
    if (cursor + B > n) {
      rng.shuffle(order);
      cursor = 0;
    }
    batch_gradient(net, Z, Y, &order[cursor], B, grad);
    cursor += B;
    const double t = double(step) / double(std::max(1, s.steps - 1));
    const double rate = s.learning_rate * (s.final_rate_ratio + (1 - s.final_rate_ratio) * 0.5 * (1 + std::cos(3.14159265358979323846 * t)));
    adam.step(net, grad, rate, s.weight_decay);
    bar.advance();
  }
  bar.finish();
  for (std::size_t l = 0; l < net.W.size(); ++l) {
    PoseCode::Layer L;
    L.in = int(net.W[l].cols()), L.out = int(net.W[l].rows());
    L.weights.resize(std::size_t(L.in) * L.out);
    for (int o = 0; o < L.out; ++o)
      for (int i = 0; i < L.in; ++i) L.weights[std::size_t(i) * L.out + o] = net.W[l](o, i);  // in-major
    L.bias.assign(net.b[l].data(), net.b[l].data() + L.out);
    code.layers.push_back(std::move(L));
  }
  code.validate("pose code (trained)");
  if (final_loss) *final_loss = (evaluate_codes(code, X) - C).squaredNorm() / std::max(1e-30f, C.squaredNorm());
  return code;
}

}  // namespace zhskin
