#include <zhskin/runtime/sh.hpp>

#include <cmath>
#include <cstdio>

int main() {
  const zhskin::ShVector y = zhskin::sh_eval(zhskin::Vec3(0, 0, 1));
  const bool ok = std::abs(y(2) - 0.4886025119029199) < 1e-12;
  std::printf("consumer: y2(+z) = %.9f %s\n", y(2), ok ? "ok" : "WRONG");
  return ok ? 0 : 1;
}
