#include "core/random.h"

#include <cmath>
#include <cstdlib>
#include <sstream>
#include <stdexcept>

namespace depthmot::core {

double Generator::normal() {
  if (has_spare_) {
    has_spare_ = false;
    return spare_;
  }
  double u1 = 1.0 - uniform();  // (0, 1]
  double u2 = uniform();
  double r = std::sqrt(-2.0 * std::log(u1));
  spare_ = r * std::sin(2.0 * M_PI * u2);
  has_spare_ = true;
  return r * std::cos(2.0 * M_PI * u2);
}

int64_t Generator::integer(int64_t low, int64_t high) {
  uint64_t range = uint64_t(high - low);
  uint64_t limit = UINT64_MAX - UINT64_MAX % range;  // rejection keeps it unbiased
  uint64_t x;
  do x = engine_();
  while (x >= limit);
  return low + int64_t(x % range);
}

std::string Generator::state() const {
  std::ostringstream out;
  out.precision(17);
  out << engine_ << ' ' << int(has_spare_) << ' ' << std::hexfloat << spare_;
  return out.str();
}

void Generator::set_state(const std::string& text) {
  std::istringstream in(text);
  std::mt19937_64 engine;
  int spare_flag = -1;
  std::string spare_text;
  in >> engine >> spare_flag >> spare_text;
  if (!in || (spare_flag != 0 && spare_flag != 1) || !(in >> std::ws).eof())
    throw std::invalid_argument("[Generator::set_state] expected the text of Generator::state(), got " +
                                std::to_string(text.size()) + " characters that are not");
  engine_ = engine;
  has_spare_ = spare_flag == 1;
  spare_ = std::strtod(spare_text.c_str(), nullptr);
}

Generator& default_generator() {
  static Generator gen(0x5eed);
  return gen;
}

void manual_seed(uint64_t seed) {
  default_generator().manual_seed(seed);
}

}  // namespace depthmot::core
