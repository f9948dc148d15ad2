// nn layers against PyTorch (tests/fixtures/nn_layers.safetensors, written by tools/fixtures/nn_layers.py):
// forward outputs and input / parameter gradients in float32, BatchNorm's running statistics, and the
// default initialisations.

#include <catch2/catch.hpp>
#include <cmath>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "core/core.h"
#include "core/io/safetensors.h"
#include "fixtures.h"
#include "nn/layers.h"

using namespace depthmot;
using core::DType;
using core::Tensor;
using depthmot::testing::Fixture;
using depthmot::testing::fixture_tensor;
using depthmot::testing::load_fixture;
using depthmot::testing::require_close;
using depthmot::testing::require_rel_close;

namespace {

const Fixture& layers_fixture() {
  static const Fixture fx = load_fixture("nn_layers");
  return fx;
}

/// Entries `<prefix><name>` with the prefix removed.
std::map<std::string, Tensor> with_prefix(const Fixture& fx, const std::string& prefix) {
  std::map<std::string, Tensor> out;
  for (const auto& [key, t] : fx)
    if (key.rfind(prefix, 0) == 0) out[key.substr(prefix.size())] = t;
  return out;
}

/// Loads the case's state into m (strict, float64 -> float32), runs it in the given mode on the case's
/// input and compares the output, the input gradient, every parameter gradient and, when the fixture has
/// them, the buffers after the call.
void check_case(const std::string& c, nn::Module& m, bool training) {
  INFO("case " << c);
  const Fixture& fx = layers_fixture();
  const auto sd = with_prefix(fx, c + ".sd.");
  const nn::LoadReport report = m.load_state_dict(sd);
  REQUIRE(report.loaded == int64_t(m.state_dict().size()));
  m.train(training);
  m.zero_grad();
  Tensor x = fixture_tensor(fx, c + ".input").to(DType::Float32);
  x.set_requires_grad();
  Tensor y = m.forward(x);
  REQUIRE(y.dtype() == DType::Float32);
  require_rel_close(y, fixture_tensor(fx, c + ".out"), 1e-5);
  y.backward(fixture_tensor(fx, c + ".grad_out").to(DType::Float32));
  require_rel_close(x.grad(), fixture_tensor(fx, c + ".grad_input"), 1e-5);
  const auto grads = with_prefix(fx, c + ".grad.");
  const auto params = m.named_parameters();
  REQUIRE(grads.size() == params.size());
  for (const auto& [name, p] : params) {
    INFO("gradient of " << name);
    REQUIRE(p.grad().defined());
    require_rel_close(p.grad(), grads.at(name), 1e-5);
  }
  const auto after = with_prefix(fx, c + ".sd_after.");
  for (const auto& [name, b] : m.named_buffers()) {
    if (after.empty()) break;
    INFO("buffer " << name << " after the call");
    if (b.dtype() == DType::Int64) {
      CHECK(b.item() == after.at(name).item());
    } else {
      require_rel_close(b, after.at(name), 1e-6);
    }
  }
}

std::vector<std::string> names_of(const nn::NamedTensors& entries) {
  std::vector<std::string> out;
  for (const auto& [name, t] : entries) out.push_back(name);
  return out;
}

/// All values in [-bound, bound], spread over most of it, with a uniform's mean and variance.
void check_uniform(const Tensor& t, double bound) {
  const auto v = t.to_vector<double>();
  const double n = double(v.size());
  double lo = 0, hi = 0, sum = 0, sq = 0;
  for (double x : v) {
    lo = std::min(lo, x);
    hi = std::max(hi, x);
    sum += x;
    sq += x * x;
  }
  INFO("n " << n << ", bound " << bound << ", min " << lo << ", max " << hi);
  CHECK(lo >= -bound);
  CHECK(hi <= bound);
  // The largest |value| of n uniform draws falls below (1 - q) bound with probability (1 - q)^n.
  const double reach = n >= 500 ? 0.98 : n >= 100 ? 0.9 : 0.5;
  CHECK(std::max(-lo, hi) >= reach * bound);
  if (n >= 500) {
    const double mean = sum / n, var = sq / n - mean * mean;
    CHECK(std::abs(mean) <= 5.0 * bound / std::sqrt(3.0 * n));  // 5 standard errors
    CHECK(var == Approx(bound * bound / 3.0).epsilon(0.15));
  }
}

}  // namespace

// ---- forward / backward vs PyTorch ---------------------------------------------------------------------

TEST_CASE("nn::Conv2d matches PyTorch: forward, input and parameter gradients", "[nn][layers]") {
  nn::Conv2d conv(3, 4, 3, core::Conv2dOptions{.stride = {2, 2}, .padding = {1, 1}});
  check_case("conv", conv, true);
  nn::Conv2d grouped(4, 6, {3, 2}, core::Conv2dOptions{.padding = {2, 1}, .dilation = {2, 1}, .groups = 2},
                     false);
  CHECK(names_of(grouped.state_dict()) == std::vector<std::string>{"weight"});
  check_case("conv_g", grouped, true);
}

TEST_CASE("nn::ConvTranspose2d matches PyTorch, including FairMOT's depthwise up-sampling", "[nn][layers]") {
  nn::ConvTranspose2d convt(
      3, 5, 3, nn::ConvTranspose2dOptions{.stride = {2, 2}, .padding = {1, 1}, .output_padding = {1, 1}});
  check_case("convt", convt, true);
  nn::ConvTranspose2d up(4, 4, 4,
                         nn::ConvTranspose2dOptions{.stride = {2, 2}, .padding = {1, 1}, .groups = 4}, false);
  CHECK(up.weight.sizes() == core::Shape{4, 1, 4, 4});
  check_case("convt_up", up, true);
}

TEST_CASE("nn::Linear matches PyTorch on a 3-D input", "[nn][layers]") {
  nn::Linear lin(5, 3);
  CHECK(names_of(lin.state_dict()) == std::vector<std::string>{"weight", "bias"});
  check_case("linear", lin, true);
}

TEST_CASE("nn::BatchNorm2d matches PyTorch in training (running stats, num_batches_tracked) and eval",
          "[nn][layers]") {
  nn::BatchNorm2d bn(3);
  check_case("bn_train", bn, true);  // fixture: num_batches_tracked 5 -> 6
  CHECK(bn.num_batches_tracked.item() == 6.0);
  check_case("bn_eval", bn, false);  // running statistics, unchanged buffers
  CHECK(bn.num_batches_tracked.item() == 6.0);
  nn::BatchNorm2d bn_m(2, 1e-3, 0.3);
  check_case("bn_m_train", bn_m, true);
  check_case("bn_m_eval", bn_m, false);
}

TEST_CASE("nn::BatchNorm2d counts training batches, also without grad, and not in eval", "[nn][layers]") {
  nn::BatchNorm2d bn(2);
  Tensor x = core::randn({2, 2, 3, 3});
  bn.forward(x);
  {
    core::NoGradGuard no_grad;
    bn.forward(x);
  }
  CHECK(bn.num_batches_tracked.item() == 2.0);
  CHECK(bn.num_batches_tracked.dtype() == DType::Int64);
  const auto mean = bn.running_mean.to_vector<double>();
  bn.eval();
  bn.forward(x);
  CHECK(bn.num_batches_tracked.item() == 2.0);
  CHECK(bn.running_mean.to_vector<double>() == mean);
}

TEST_CASE("nn::DCN matches torchvision's deform_conv2d behind FairMOT's chunk / cat / sigmoid wrapper",
          "[nn][layers]") {
  nn::DCN dcn(3, 4);
  check_case("dcn", dcn, true);
  nn::DCN dcn_s2(2, 3, 3, 2, 1);
  check_case("dcn_s2", dcn_s2, true);
}

TEST_CASE("nn activations, pooling, upsampling and reflection padding match PyTorch", "[nn][layers]") {
  nn::ReLU relu;
  check_case("relu", relu, true);
  nn::ELU elu(0.7);
  check_case("elu", elu, true);
  nn::Sigmoid sigmoid;
  check_case("sigmoid", sigmoid, true);
  nn::MaxPool2d maxpool(3, 2, 1);
  check_case("maxpool", maxpool, true);
  nn::MaxPool2d maxpool_ceil(2, 2, 0, true);
  check_case("maxpool_ceil", maxpool_ceil, true);
  nn::AvgPool2d avgpool(3, 2, 1, false, false);
  check_case("avgpool", avgpool, true);
  nn::AvgPool2d avgpool2(2, 2);
  check_case("avgpool2", avgpool2, true);
  nn::Upsample nearest(2.0);
  check_case("up_nearest", nearest, true);
  nn::Upsample bilinear(2.0, nn::Upsample::Mode::Bilinear);
  check_case("up_bilinear", bilinear, true);
  nn::Upsample bilinear_ac(2.0, nn::Upsample::Mode::Bilinear, true);
  check_case("up_bilinear_ac", bilinear_ac, true);
  nn::ReflectionPad2d pad1(1), pad2(2);
  check_case("reflect1", pad1, true);
  check_case("reflect2", pad2, true);
  for (nn::Module* m : std::vector<nn::Module*>{&relu, &elu, &maxpool, &nearest, &pad1})
    CHECK(m->state_dict().empty());
}

TEST_CASE("nn::Sequential runs its children in order (monodepth2's pad / conv / ELU block)", "[nn][layers]") {
  nn::Sequential seq;
  seq.push_back(std::make_shared<nn::ReflectionPad2d>(1));
  auto conv = seq.push_back(std::make_shared<nn::Conv2d>(2, 3, 3));
  seq.push_back(std::make_shared<nn::ELU>());
  CHECK(seq.size() == 3);
  CHECK(seq[1].get() == conv.get());
  CHECK(names_of(seq.state_dict()) == std::vector<std::string>{"1.weight", "1.bias"});
  check_case("seq", seq, true);
  nn::Sequential empty;
  Tensor x = core::randn({1, 2, 3, 3});
  CHECK(empty.forward(x).is_same(x));
}

// ---- initialisation ------------------------------------------------------------------------------------

TEST_CASE("nn default init: kaiming_uniform(a = sqrt(5)) weights and fan-in biases", "[nn][layers][init]") {
  core::Generator gen(42);
  nn::Conv2d conv(16, 32, 3, {}, true, &gen);
  check_uniform(conv.weight, 1.0 / 12.0);  // fan_in 16 * 3 * 3
  check_uniform(conv.bias, 1.0 / 12.0);
  nn::Conv2d grouped(8, 8, 3, core::Conv2dOptions{.groups = 4}, true, &gen);
  CHECK(grouped.weight.sizes() == core::Shape{8, 2, 3, 3});
  check_uniform(grouped.weight, 1.0 / std::sqrt(18.0));
  // Transposed: fan_in from weight dim 1 (out / groups), not from in_channels.
  nn::ConvTranspose2d convt(8, 16, 4, {}, true, &gen);
  CHECK(convt.weight.sizes() == core::Shape{8, 16, 4, 4});
  check_uniform(convt.weight, 1.0 / 16.0);
  check_uniform(convt.bias, 1.0 / 16.0);
  nn::ConvTranspose2d up(8, 8, 4, nn::ConvTranspose2dOptions{.groups = 8}, false, &gen);
  check_uniform(up.weight, 0.25);
  CHECK_FALSE(up.bias.defined());
  nn::Linear lin(64, 10, true, &gen);
  check_uniform(lin.weight, 1.0 / 8.0);
  check_uniform(lin.bias, 1.0 / 8.0);
  nn::Linear no_bias(4, 2, false, &gen);
  CHECK(names_of(no_bias.named_parameters()) == std::vector<std::string>{"weight"});
}

TEST_CASE("nn init draws from the generator passed in, reproducibly", "[nn][layers][init]") {
  core::Generator a(5), b(5), c(6);
  nn::Conv2d ca(3, 4, 3, {}, true, &a), cb(3, 4, 3, {}, true, &b), cc(3, 4, 3, {}, true, &c);
  CHECK(ca.weight.to_vector<float>() == cb.weight.to_vector<float>());
  CHECK(ca.bias.to_vector<float>() == cb.bias.to_vector<float>());
  CHECK(ca.weight.to_vector<float>() != cc.weight.to_vector<float>());
  // The default generator is used when none is given.
  core::manual_seed(9);
  nn::Linear l1(6, 3);
  core::manual_seed(9);
  nn::Linear l2(6, 3);
  CHECK(l1.weight.to_vector<float>() == l2.weight.to_vector<float>());
}

TEST_CASE("nn::BatchNorm2d init: weight 1, bias 0, running stats 0 / 1, num_batches_tracked 0",
          "[nn][layers][init]") {
  nn::BatchNorm2d bn(3);
  CHECK(names_of(bn.state_dict()) ==
        std::vector<std::string>{"weight", "bias", "running_mean", "running_var", "num_batches_tracked"});
  CHECK(names_of(bn.named_parameters()) == std::vector<std::string>{"weight", "bias"});
  CHECK(bn.weight.to_vector<double>() == std::vector<double>(3, 1.0));
  CHECK(bn.bias.to_vector<double>() == std::vector<double>(3, 0.0));
  CHECK(bn.running_mean.to_vector<double>() == std::vector<double>(3, 0.0));
  CHECK(bn.running_var.to_vector<double>() == std::vector<double>(3, 1.0));
  CHECK(bn.num_batches_tracked.dim() == 0);
  CHECK(bn.num_batches_tracked.item() == 0.0);
  CHECK(bn.eps == 1e-5);
  CHECK(bn.momentum == 0.1);
}

TEST_CASE("nn::DCN: FairMOT's key order and DCNv2's init (zero offset conv, zero bias)",
          "[nn][layers][init]") {
  core::Generator gen(11);
  nn::DCN dcn(16, 5, 3, 1, 1, 1, 1, &gen);
  // As dla_up.ida_0.proj_1.conv.* in fairmot_dla34_state_dict.tsv, and as the fixture script's PyTorch DCN.
  const std::vector<std::string> keys = {"weight", "bias", "conv_offset_mask.weight",
                                         "conv_offset_mask.bias"};
  CHECK(names_of(dcn.state_dict()) == keys);
  std::map<std::string, std::string> meta;
  core::io::load_safetensors(DEPTHMOT_FIXTURE_DIR "/nn_module.safetensors", &meta);
  std::ostringstream joined;
  for (size_t i = 0; i < keys.size(); ++i) joined << (i ? "\n" : "") << keys[i];
  CHECK(meta.at("dcn_keys") == joined.str());
  CHECK(dcn.type_name() == "DCN");
  CHECK(dcn.conv_offset_mask->weight.sizes() == core::Shape{27, 16, 3, 3});
  CHECK(dcn.conv_offset_mask->bias.sizes() == core::Shape{27});
  CHECK(dcn.conv_offset_mask->weight.to_vector<double>() == std::vector<double>(27 * 16 * 9, 0.0));
  CHECK(dcn.conv_offset_mask->bias.to_vector<double>() == std::vector<double>(27, 0.0));
  CHECK(dcn.bias.to_vector<double>() == std::vector<double>(5, 0.0));
  check_uniform(dcn.weight, 1.0 / 12.0);  // 1 / sqrt(16 * 3 * 3)
  for (const auto& [name, p] : dcn.named_parameters()) CHECK(p.requires_grad());
  // At init the offsets are 0 and every mask is sigmoid(0) = 0.5: half a plain convolution.
  Tensor x = core::randn({1, 16, 5, 6});
  Tensor expected = core::conv2d(x, dcn.weight, dcn.bias, core::Conv2dOptions{.padding = {1, 1}}) * 0.5;
  require_rel_close(dcn.forward(x), expected, 1e-5);
}

TEST_CASE("nn::fill_up_weights equals FairMOT's bilinear kernels exactly", "[nn][layers][init]") {
  const Fixture& fx = layers_fixture();
  for (int64_t k : {4, 8, 3, 2}) {
    INFO("kernel " << k);
    const Tensor expected = fixture_tensor(fx, "fill_up.k" + std::to_string(k));
    const int64_t c = expected.size(0);
    nn::ConvTranspose2d up(c, c, k, nn::ConvTranspose2dOptions{.groups = c}, false);
    nn::fill_up_weights(up.weight);  // a parameter: works in grad mode
    require_close(up.weight, expected, 0.0, 0.0);
    CHECK(up.weight.requires_grad());
  }
  // f = 2, c = 0.75: the 1-D profile is [0.25, 0.75, 0.75, 0.25].
  Tensor w = core::zeros({2, 1, 4, 4});
  nn::fill_up_weights(w);
  CHECK(w.at({1, 0, 1, 2}) == 0.5625);
  CHECK(w.at({0, 0, 0, 3}) == 0.0625);
  CHECK_THROWS_AS(nn::fill_up_weights(core::zeros({4, 4})), std::invalid_argument);
}

TEST_CASE("nn layers reject bad configurations", "[nn][layers]") {
  CHECK_THROWS_AS(nn::Conv2d(3, 4, 3, core::Conv2dOptions{.groups = 2}), std::invalid_argument);
  CHECK_THROWS_AS(nn::Conv2d(0, 4, 3), std::invalid_argument);
  CHECK_THROWS_AS(nn::ConvTranspose2d(4, 6, 2, nn::ConvTranspose2dOptions{.groups = 4}),
                  std::invalid_argument);
  CHECK_THROWS_AS(nn::DCN(4, 4, 3, 1, 1, 1, 2), std::invalid_argument);
  CHECK_THROWS_AS(nn::Linear(0, 3), std::invalid_argument);
  CHECK_THROWS_AS(nn::BatchNorm2d(0), std::invalid_argument);
  CHECK_THROWS_AS(nn::Upsample(0.0), std::invalid_argument);
  CHECK_THROWS_AS(nn::Upsample(2.0, nn::Upsample::Mode::Nearest, true), std::invalid_argument);
  CHECK_THROWS_AS(nn::MaxPool2d(0, 1), std::invalid_argument);
  // Shape errors come from the core ops.
  nn::Conv2d conv(3, 4, 3);
  CHECK_THROWS_AS(conv.forward(core::zeros({1, 2, 5, 5})), std::invalid_argument);
}

TEST_CASE("nn::Conv2d / ConvTranspose2d keep the options they are given (GCC 12 by-value regression)",
          "[nn][layers]") {
  nn::Conv2d plain(2, 3, 3);
  CHECK(plain.options.stride == std::array<int64_t, 2>{1, 1});
  CHECK(plain.options.padding == std::array<int64_t, 2>{0, 0});
  CHECK(plain.options.dilation == std::array<int64_t, 2>{1, 1});
  CHECK(plain.options.groups == 1);
  nn::Conv2d strided(2, 4, {3, 1}, core::Conv2dOptions{.stride = {2, 2}}, false);
  CHECK(strided.options.padding == std::array<int64_t, 2>{0, 0});
  CHECK(strided.weight.sizes() == core::Shape{4, 2, 3, 1});
  CHECK(plain.forward(core::zeros({1, 2, 6, 7})).sizes() == core::Shape{1, 3, 4, 5});
  nn::ConvTranspose2d t(2, 2, 4, nn::ConvTranspose2dOptions{.stride = {2, 2}}, false);
  CHECK(t.options.padding == std::array<int64_t, 2>{0, 0});
  CHECK(t.options.output_padding == std::array<int64_t, 2>{0, 0});
  CHECK(t.forward(core::zeros({1, 2, 3, 3})).sizes() == core::Shape{1, 2, 8, 8});
}
