// nn::Module: PyTorch names and state_dict order, load_state_dict, modes, gradients and freezing.
// Expected key lists are written out by hand and also checked against PyTorch's (tools/fixtures/nn_layers.py
// stores them in tests/fixtures/nn_module.safetensors' metadata).

#include <catch2/catch.hpp>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/core.h"
#include "core/io/safetensors.h"
#include "fixtures.h"
#include "nn/layers.h"
#include "nn/module.h"

using namespace depthmot;
using core::DType;
using core::Tensor;
using depthmot::testing::require_close;
using depthmot::testing::require_rel_close;

namespace {

std::vector<std::string> names_of(const nn::NamedTensors& entries) {
  std::vector<std::string> out;
  for (const auto& [name, t] : entries) out.push_back(name);
  return out;
}

std::vector<std::string> split_lines(const std::string& s) {
  std::vector<std::string> out;
  std::istringstream in(s);
  for (std::string line; std::getline(in, line);) out.push_back(line);
  return out;
}

struct ModuleFixture {
  std::map<std::string, Tensor> tensors;
  std::map<std::string, std::string> meta;
};

const ModuleFixture& module_fixture() {
  static const ModuleFixture fx = [] {
    ModuleFixture f;
    f.tensors = core::io::load_safetensors(DEPTHMOT_FIXTURE_DIR "/nn_module.safetensors", &f.meta);
    return f;
  }();
  return fx;
}

/// The fixture's `sd.<key>` entries with the prefix removed.
std::map<std::string, Tensor> fixture_state_dict() {
  std::map<std::string, Tensor> out;
  for (const auto& [key, t] : module_fixture().tensors)
    if (key.rfind("sd.", 0) == 0) out[key.substr(3)] = t;
  return out;
}

/// Sequential(Conv2d(2, 3, 3, padding=1, bias=False), BatchNorm2d(3), ReLU(),
///            Sequential(Conv2d(3, 4, 1), BatchNorm2d(4)))
std::shared_ptr<nn::Sequential> nested_model() {
  core::Generator gen(3);
  core::Conv2dOptions pad1;
  pad1.padding = {1, 1};
  auto inner = std::make_shared<nn::Sequential>();
  inner->push_back(std::make_shared<nn::Conv2d>(3, 4, 1, core::Conv2dOptions{}, true, &gen));
  inner->push_back(std::make_shared<nn::BatchNorm2d>(4));
  return std::make_shared<nn::Sequential>(std::vector<std::shared_ptr<nn::Module>>{
      std::make_shared<nn::Conv2d>(2, 3, 3, pad1, false, &gen), std::make_shared<nn::BatchNorm2d>(3),
      std::make_shared<nn::ReLU>(), inner});
}

const std::vector<std::string> kNestedKeys = {"0.weight",
                                              "1.weight",
                                              "1.bias",
                                              "1.running_mean",
                                              "1.running_var",
                                              "1.num_batches_tracked",
                                              "3.0.weight",
                                              "3.0.bias",
                                              "3.1.weight",
                                              "3.1.bias",
                                              "3.1.running_mean",
                                              "3.1.running_var",
                                              "3.1.num_batches_tracked"};

/// Registers a child first, then a buffer, then a parameter: PyTorch still lists the parameter first.
class Custom : public nn::Module {
 public:
  Custom() : Module("Custom") {
    child = register_module("child", std::make_shared<nn::Linear>(2, 2));
    buf = register_buffer("buf", core::zeros({2}));
    scale = register_parameter("scale", core::ones({2}));
  }
  std::shared_ptr<nn::Linear> child;
  Tensor buf, scale;
};

std::vector<std::vector<double>> snapshot(const nn::Module& m) {
  std::vector<std::vector<double>> out;
  for (const auto& [name, t] : m.state_dict()) out.push_back(t.to_vector<double>());
  return out;
}

}  // namespace

TEST_CASE("nn::Module: state_dict keys of a nested Sequential are PyTorch's, in PyTorch's order",
          "[nn][module]") {
  auto m = nested_model();
  const auto keys = names_of(m->state_dict());
  CHECK(keys == kNestedKeys);
  CHECK(keys == split_lines(module_fixture().meta.at("nested_keys")));
  CHECK(names_of(m->named_parameters()) == split_lines(module_fixture().meta.at("nested_parameters")));
  CHECK(names_of(m->named_buffers()) == split_lines(module_fixture().meta.at("nested_buffers")));
  // num_batches_tracked is an Int64 scalar, everything else float32.
  for (const auto& [name, t] : m->state_dict()) {
    INFO(name);
    if (name.find("num_batches_tracked") != std::string::npos) {
      CHECK(t.dtype() == DType::Int64);
      CHECK(t.dim() == 0);
    } else {
      CHECK(t.dtype() == DType::Float32);
    }
  }
}

TEST_CASE("nn::Module: own parameters, then own buffers, then children, whatever the registration order",
          "[nn][module]") {
  Custom c;
  const std::vector<std::string> expected = {"scale", "buf", "child.weight", "child.bias"};
  CHECK(names_of(c.state_dict()) == expected);
  CHECK(names_of(c.state_dict()) == split_lines(module_fixture().meta.at("custom_keys")));
  CHECK(names_of(c.named_parameters()) == std::vector<std::string>{"scale", "child.weight", "child.bias"});
  CHECK(names_of(c.named_buffers()) == std::vector<std::string>{"buf"});
}

TEST_CASE("nn::Module: named_parameters / buffers / parameters / children / modules share the handles",
          "[nn][module]") {
  auto m = nested_model();
  auto conv0 = std::dynamic_pointer_cast<nn::Conv2d>((*m)[0]);
  auto bn1 = std::dynamic_pointer_cast<nn::BatchNorm2d>((*m)[1]);
  REQUIRE(conv0);
  REQUIRE(bn1);
  CHECK_FALSE(conv0->bias.defined());  // bias=False: no entry at all
  const auto params = m->named_parameters();
  REQUIRE(params.size() == 7);
  CHECK(params[0].second.is_same(conv0->weight));
  CHECK(params[1].second.is_same(bn1->weight));
  CHECK(params[2].second.is_same(bn1->bias));
  for (const auto& [name, p] : params) {
    INFO(name);
    CHECK(p.requires_grad());
  }
  const auto plist = m->parameters();
  REQUIRE(plist.size() == params.size());
  for (size_t i = 0; i < plist.size(); ++i) CHECK(plist[i].is_same(params[i].second));
  const auto buffers = m->named_buffers();
  REQUIRE(buffers.size() == 6);
  CHECK(buffers[0].second.is_same(bn1->running_mean));
  CHECK(buffers[2].second.is_same(bn1->num_batches_tracked));
  for (const auto& [name, b] : buffers) CHECK_FALSE(b.requires_grad());

  const auto children = m->named_children();
  REQUIRE(children.size() == 4);
  CHECK(children[0].first == "0");
  CHECK(children[3].first == "3");
  CHECK(children[2].second->type_name() == "ReLU");
  std::vector<std::string> module_names, type_names;
  for (const auto& [name, mod] : m->named_modules()) {
    module_names.push_back(name);
    type_names.push_back(mod->type_name());
  }
  CHECK(module_names == std::vector<std::string>{"", "0", "1", "2", "3", "3.0", "3.1"});
  CHECK(type_names == std::vector<std::string>{"Sequential", "Conv2d", "BatchNorm2d", "ReLU", "Sequential",
                                               "Conv2d", "BatchNorm2d"});
  CHECK(m->size() == 4);
}

TEST_CASE("nn::Module: strict load_state_dict converts float64 to float32 and reproduces PyTorch",
          "[nn][module]") {
  auto m = nested_model();
  const auto sd = fixture_state_dict();
  const nn::LoadReport report = m->load_state_dict(sd);
  CHECK(report.ok());
  CHECK(report.loaded == 13);
  for (const auto& [name, t] : m->state_dict()) {
    INFO(name);
    const Tensor& src = sd.at(name);
    CHECK(t.dtype() == (name.find("num_batches") != std::string::npos ? DType::Int64 : DType::Float32));
    require_close(t, src.to(t.dtype()), 0.0, 0.0);  // rounded once, as PyTorch's copy_
    const bool is_buffer =
        name.find("running") != std::string::npos || name.find("num_batches") != std::string::npos;
    CHECK(t.requires_grad() == !is_buffer);  // loading keeps parameters trainable and buffers not
  }
  auto bn1 = std::dynamic_pointer_cast<nn::BatchNorm2d>((*m)[1]);
  CHECK(bn1->num_batches_tracked.item() == 7.0);
  m->eval();
  Tensor x = module_fixture().tensors.at("input").to(DType::Float32);
  require_rel_close(m->forward(x), module_fixture().tensors.at("out_eval"), 1e-5);
}

TEST_CASE("nn::Module: strict load_state_dict names every bad key and changes nothing", "[nn][module]") {
  auto m = nested_model();
  const auto before = snapshot(*m);
  auto sd = fixture_state_dict();
  sd.erase("3.1.running_var");                                 // missing
  sd["3.2.weight"] = core::zeros({4});                         // unexpected
  sd["0.weight"] = core::zeros({3, 2, 1, 1}, DType::Float64);  // wrong shape
  try {
    m->load_state_dict(sd);
    FAIL("load_state_dict did not throw");
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    INFO(msg);
    CHECK(msg.find("3.1.running_var") != std::string::npos);
    CHECK(msg.find("3.2.weight") != std::string::npos);
    CHECK(msg.find("0.weight: file [3, 2, 1, 1] vs model [3, 2, 3, 3]") != std::string::npos);
    CHECK(msg.find("Sequential") != std::string::npos);
  }
  CHECK(snapshot(*m) == before);

  // One problem alone is enough to refuse.
  auto only_unexpected = fixture_state_dict();
  only_unexpected["extra"] = core::zeros({1});
  CHECK_THROWS_AS(m->load_state_dict(only_unexpected), std::runtime_error);
  CHECK(snapshot(*m) == before);
}

TEST_CASE("nn::Module: non-strict load_state_dict loads what matches and reports the rest", "[nn][module]") {
  auto m = nested_model();
  auto conv0 = std::dynamic_pointer_cast<nn::Conv2d>((*m)[0]);
  const auto conv0_before = conv0->weight.to_vector<double>();
  auto sd = fixture_state_dict();
  sd.erase("3.1.running_var");
  sd["3.2.weight"] = core::zeros({4});
  sd["0.weight"] = core::zeros({3, 2, 1, 1}, DType::Float64);
  const nn::LoadReport r = m->load_state_dict(sd, false);
  CHECK_FALSE(r.ok());
  CHECK(r.missing == std::vector<std::string>{"3.1.running_var"});
  CHECK(r.unexpected == std::vector<std::string>{"3.2.weight"});
  REQUIRE(r.wrong_shape.size() == 1);
  CHECK(r.wrong_shape[0].rfind("0.weight:", 0) == 0);
  CHECK(r.loaded == 11);
  CHECK(conv0->weight.to_vector<double>() == conv0_before);  // the wrong-shape entry is left alone
  auto bn31 =
      std::dynamic_pointer_cast<nn::BatchNorm2d>((*std::dynamic_pointer_cast<nn::Sequential>((*m)[3]))[1]);
  require_close(bn31->running_mean, sd.at("3.1.running_mean"), 1e-7, 0.0);
  CHECK(bn31->running_var.to_vector<double>() == std::vector<double>(4, 1.0));  // missing: untouched
  const std::string text = r.describe();
  CHECK(text.find("1 missing key(s)") != std::string::npos);
  CHECK(text.find("1 unexpected key(s)") != std::string::npos);
  CHECK(text.find("wrong shape") != std::string::npos);
  CHECK(nn::LoadReport{}.ok());
  CHECK(nn::LoadReport{}.describe().empty());
  CHECK(r.summary() == text);  // short lists are listed in full

  // Long lists, as a DepthMOT network started from FairMOT weights: counted per top-level module.
  nn::LoadReport fresh;
  for (int i = 0; i < 10; ++i) fresh.missing.push_back("pose_encoder.layer" + std::to_string(i) + ".weight");
  fresh.missing.push_back("depth_decoder.conv.weight");
  fresh.missing.push_back("pose_encoder.fc.bias");
  fresh.wrong_shape.push_back("hm.2.weight: file [2, 256, 1, 1] vs model [1, 256, 1, 1]");
  CHECK(fresh.summary(8) ==
        "12 missing key(s):\n  pose_encoder.* (11)\n  depth_decoder.* (1)\n"
        "1 key(s) with the wrong shape:\n  hm.2.weight: file [2, 256, 1, 1] vs model [1, 256, 1, 1]\n");
  CHECK(fresh.describe().find("pose_encoder.layer9.weight") != std::string::npos);
}

TEST_CASE("nn::Module: ignore_prefixes hides checkpoint-only keys such as base.fc.", "[nn][module]") {
  auto m = nested_model();
  auto sd = fixture_state_dict();
  sd["base.fc.weight"] = core::zeros({10, 4, 1, 1});
  sd["base.fc.bias"] = core::zeros({10});
  CHECK_THROWS_AS(m->load_state_dict(sd), std::runtime_error);
  const nn::LoadReport r = m->load_state_dict(sd, true, {"base.fc."});
  CHECK(r.ok());
  CHECK(r.loaded == 13);
  // Only the prefix is matched: other keys are still unexpected.
  sd["base.fcx"] = core::zeros({1});
  const nn::LoadReport r2 = m->load_state_dict(sd, false, {"base.fc."});
  CHECK(r2.unexpected == std::vector<std::string>{"base.fcx"});
}

TEST_CASE("nn::Module: train() / eval() reach every descendant", "[nn][module]") {
  auto m = nested_model();
  auto all_modes = [&](bool expected) {
    for (const auto& [name, mod] : m->named_modules()) {
      INFO(name);
      CHECK(mod->is_training() == expected);
    }
  };
  all_modes(true);  // modules start in training mode, as in PyTorch
  m->eval();
  all_modes(false);
  m->train();
  all_modes(true);
  m->train(false);
  all_modes(false);
  // Training one subtree leaves the rest alone.
  (*m)[3]->train();
  CHECK_FALSE(m->is_training());
  CHECK_FALSE((*m)[1]->is_training());
  CHECK((*m)[3]->is_training());
  for (const auto& [name, mod] : (*m)[3]->named_modules()) CHECK(mod->is_training());

  // Eval mode changes what BatchNorm computes: running statistics instead of batch statistics.
  m->load_state_dict(fixture_state_dict());
  m->eval();
  Tensor x = module_fixture().tensors.at("input").to(DType::Float32);
  Tensor y_eval = m->forward(x);
  m->train();
  Tensor y_train = m->forward(x);
  CHECK(core::amax(core::abs(y_eval - y_train)).item() > 1e-2);
}

TEST_CASE("nn::Module: zero_grad drops every parameter gradient", "[nn][module]") {
  auto m = nested_model();
  Tensor x = core::randn({2, 2, 5, 4});
  core::sum(m->forward(x)).backward();
  for (const auto& [name, p] : m->named_parameters()) {
    INFO(name);
    CHECK(p.grad().defined());
  }
  m->zero_grad();
  for (const auto& [name, p] : m->named_parameters()) CHECK_FALSE(p.grad().defined());
}

TEST_CASE("nn::Module: set_requires_grad freezes a subtree", "[nn][module]") {
  auto m = nested_model();
  auto inner = (*m)[3];
  inner->set_requires_grad(false);
  for (const auto& [name, p] : m->named_parameters()) {
    INFO(name);
    CHECK(p.requires_grad() == (name.rfind("3.", 0) != 0));
  }
  Tensor x = core::randn({2, 2, 5, 4});
  core::sum(m->forward(x)).backward();
  for (const auto& [name, p] : m->named_parameters()) {
    INFO(name);
    CHECK(p.grad().defined() == (name.rfind("3.", 0) != 0));
  }
  for (const auto& [name, b] : m->named_buffers()) CHECK_FALSE(b.requires_grad());
  m->set_requires_grad(true);
  for (const auto& [name, p] : m->named_parameters()) CHECK(p.requires_grad());
}

TEST_CASE("nn::Module: duplicate, empty and dotted names throw", "[nn][module]") {
  nn::Module m("Thing");
  m.register_parameter("w", core::zeros({2}));
  m.register_buffer("b", core::zeros({2}));
  m.register_module("c", std::make_shared<nn::ReLU>());
  CHECK_THROWS_AS(m.register_parameter("w", core::zeros({2})), std::invalid_argument);
  CHECK_THROWS_AS(m.register_buffer("w", core::zeros({2})), std::invalid_argument);
  CHECK_THROWS_AS(m.register_parameter("b", core::zeros({2})), std::invalid_argument);
  CHECK_THROWS_AS(m.register_module("w", std::make_shared<nn::ReLU>()), std::invalid_argument);
  CHECK_THROWS_AS(m.register_parameter("c", core::zeros({2})), std::invalid_argument);
  CHECK_THROWS_AS(m.register_module("c", std::make_shared<nn::ReLU>()), std::invalid_argument);
  CHECK_THROWS_AS(m.register_parameter("a.b", core::zeros({2})), std::invalid_argument);
  CHECK_THROWS_AS(m.register_buffer("", core::zeros({2})), std::invalid_argument);
  CHECK_THROWS_AS(m.register_module("x.y", std::make_shared<nn::ReLU>()), std::invalid_argument);
  CHECK_THROWS_AS(m.register_module("z", std::shared_ptr<nn::ReLU>()), std::invalid_argument);
  CHECK_THROWS_WITH(m.register_parameter("w", core::zeros({2})), Catch::Contains("Thing"));
  // Nothing was added by the failed calls.
  CHECK(names_of(m.state_dict()) == std::vector<std::string>{"w", "b"});
  CHECK(m.named_children().size() == 1);
  // An undefined parameter (bias=False) takes the name but has no state_dict entry.
  m.register_parameter("opt", Tensor());
  CHECK_THROWS_AS(m.register_parameter("opt", core::zeros({1})), std::invalid_argument);
  CHECK(names_of(m.named_parameters()) == std::vector<std::string>{"w"});
  // The base forward refuses, naming the type.
  CHECK_THROWS_AS(m.forward(core::zeros({1})), std::logic_error);
  CHECK_THROWS_WITH(m.forward(core::zeros({1})), Catch::Contains("Thing"));
}

TEST_CASE("nn::Module: registered parameters require grad unless asked not to", "[nn][module]") {
  nn::Module m;
  Tensor a = m.register_parameter("a", core::zeros({2}));
  Tensor b = m.register_parameter("b", core::zeros({2}), false);
  CHECK(a.requires_grad());
  CHECK_FALSE(b.requires_grad());
  CHECK(names_of(m.named_parameters()) == std::vector<std::string>{"a", "b"});
  // Values loaded into a parameter show through the handle kept by the caller.
  m.load_state_dict({{"a", core::full({2}, 2.5, DType::Float64)}, {"b", core::ones({2})}});
  CHECK(a.to_vector<double>() == std::vector<double>{2.5, 2.5});
  CHECK(a.dtype() == DType::Float32);
  CHECK(a.is_leaf());
}
