#include "core/selfcheck.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <vector>

#include "core/autograd/gradcheck.h"
#include "core/core.h"

namespace depthmot::core {

namespace {

bool run_gradcheck() {
  Generator gen(7);
  Tensor w = randn({3, 4}, DType::Float64, &gen).set_requires_grad();
  Tensor x = randn({5, 4}, DType::Float64, &gen).set_requires_grad();
  Tensor t = randint(0, 3, {5}, &gen);
  auto f = [&](const std::vector<Tensor>& in) {
    Tensor h = tanh(linear(in[1], in[0]));
    return cross_entropy(h * 3.0, t) + mean(softplus(h)) * mean(sigmoid(in[1]));
  };
  GradcheckResult r = gradcheck(f, {w, x});
  std::printf("gradcheck (linear, tanh, cross_entropy, softplus, sigmoid; float64): %s\n",
              r.ok ? "ok" : "FAILED");
  if (!r.ok) std::printf("%s", r.report.c_str());
  return r.ok;
}

// Three interleaved spiral arms, `per_class` points each, with a little noise.
void spiral(int per_class, Generator& gen, Tensor& x, Tensor& y) {
  int n = 3 * per_class;
  x = empty({n, 2});
  y = empty({n}, DType::Int64);
  float* px = x.data<float>();
  int64_t* py = y.data<int64_t>();
  for (int c = 0; c < 3; ++c) {
    for (int i = 0; i < per_class; ++i) {
      double r = double(i) / per_class;
      double a = c * 2.0 * M_PI / 3 + 4.0 * r + 0.15 * gen.normal();
      int k = c * per_class + i;
      px[2 * k] = float(r * std::cos(a));
      px[2 * k + 1] = float(r * std::sin(a));
      py[k] = c;
    }
  }
}

// PyTorch's nn.Linear initialisation: uniform(-1/sqrt(fan_in), 1/sqrt(fan_in)) for weight and bias.
Tensor init_uniform(const Shape& sizes, int64_t fan_in, Generator& gen) {
  Tensor t = rand(sizes, DType::Float32, &gen);
  double b = 1.0 / std::sqrt(double(fan_in));
  t.mul_(2 * b).add_(scalar_tensor(-b));
  return t.set_requires_grad();
}

}  // namespace

bool run_selfcheck(const SelfcheckOptions& opt) {
  bool ok = run_gradcheck();

  Generator gen(opt.seed);
  Tensor x, y;
  spiral(200, gen, x, y);
  const int h = opt.hidden;
  std::vector<Tensor> params = {init_uniform({h, 2}, 2, gen), init_uniform({h}, 2, gen),
                                init_uniform({h, h}, h, gen), init_uniform({h}, h, gen),
                                init_uniform({3, h}, h, gen), init_uniform({3}, h, gen)};
  std::vector<Tensor> velocity;
  for (const Tensor& p : params) velocity.push_back(zeros_like(p));

  std::printf("training a 2-%d-%d-3 MLP on %ld spiral points (SGD lr %.3g, momentum 0.9)\n", h, h,
              long(x.size(0)), opt.lr);
  auto start = std::chrono::steady_clock::now();
  double first = 0, last = 0, accuracy = 0;
  for (int step = 1; step <= opt.steps; ++step) {
    Tensor a = tanh(linear(x, params[0], params[1]));
    Tensor b = tanh(linear(a, params[2], params[3]));
    Tensor logits = linear(b, params[4], params[5]);
    Tensor loss = cross_entropy(logits, y);
    for (const Tensor& p : params) p.reset_grad();
    loss.backward();
    {
      NoGradGuard guard;
      for (size_t i = 0; i < params.size(); ++i) {
        velocity[i].mul_(0.9).add_(params[i].grad());
        params[i].add_(velocity[i], -opt.lr);
      }
    }
    last = loss.item();
    if (step == 1) first = last;
    if (step == 1 || step % 50 == 0 || step == opt.steps) {
      accuracy = mean(eq(argmax(logits, 1), y).to(DType::Float32)).item();
      std::printf("step %4d  loss %.4f  accuracy %5.1f%%\n", step, last, 100 * accuracy);
    }
  }
  double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  bool trained = last < opt.target_loss && last < first;
  std::printf("loss %.4f -> %.4f in %d steps (%.2f s): %s (target < %.3g)\n", first, last, opt.steps, seconds,
              trained ? "ok" : "FAILED", opt.target_loss);
  return ok && trained;
}

}  // namespace depthmot::core
