#include "scorer/noise_schedule.h"

#include <cmath>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace pb {
namespace {

using ::testing::HasSubstr;

constexpr long double kPi = 3.141592653589793238462643383279502884L;

long double CosineAlphaBar(long double u) {
  const long double c = std::cos((u + 0.008L) / 1.008L * kPi / 2);
  return c * c;
}

// alphas_cumprod from the betas' definition, accumulated in long double.
std::vector<long double> CosineCumprod(int steps) {
  std::vector<long double> cumprod(steps);
  long double product = 1.0L;
  for (int i = 0; i < steps; ++i) {
    const long double beta = std::fmin(
        1.0L - CosineAlphaBar((i + 1.0L) / steps) / CosineAlphaBar(i / (long double)steps), 0.999L);
    product *= 1.0L - beta;
    cumprod[i] = product;
  }
  return cumprod;
}

TEST(NoiseScheduleTest, CosineMatchesLongDoubleCumprod) {
  const NoiseSchedule schedule = CosineSchedule(1000);
  ASSERT_EQ(schedule.num_timesteps(), 1000);
  EXPECT_EQ(schedule.name, "cosine");
  const std::vector<long double> expected = CosineCumprod(1000);
  for (int t = 0; t < 1000; ++t) {
    EXPECT_NEAR(schedule.alphas_cumprod[t], double(expected[t]),
                1e-12 * double(expected[t]) + 1e-15)
        << "t=" << t;
  }
}

// Without the 0.999 cap the product telescopes: abar_t = alpha_bar((t+1)/T) / alpha_bar(0).
TEST(NoiseScheduleTest, CosineTelescopesWhereBetaIsNotCapped) {
  const NoiseSchedule schedule = CosineSchedule(1000);
  for (int t = 0; t < 990; ++t) {
    const double expected = double(CosineAlphaBar((t + 1) / 1000.0L) / CosineAlphaBar(0));
    EXPECT_NEAR(schedule.alphas_cumprod[t], expected, 1e-10) << "t=" << t;
  }
}

TEST(NoiseScheduleTest, CosineEndpointsAndMonotonicity) {
  const NoiseSchedule schedule = CosineSchedule(1000);
  EXPECT_GT(schedule.alphas_cumprod[0], 0.9999);
  EXPECT_LT(schedule.alphas_cumprod[0], 1.0);
  // The last beta is capped at 0.999, so abar_999 = abar_998 / 1000.
  EXPECT_NEAR(schedule.alphas_cumprod[999], schedule.alphas_cumprod[998] * 0.001, 1e-18);
  EXPECT_LT(schedule.alphas_cumprod[999], 1e-6);
  // Half-way in time is about half-way in signal: cos^2(0.504 pi / 2) / alpha_bar(0) ~ 0.494.
  EXPECT_NEAR(schedule.alphas_cumprod[499], 0.5, 0.02);
  for (int t = 1; t < 1000; ++t) {
    EXPECT_LT(schedule.alphas_cumprod[t], schedule.alphas_cumprod[t - 1]) << "t=" << t;
  }
}

TEST(NoiseScheduleTest, LinearMatchesLongDoubleCumprod) {
  const NoiseSchedule schedule = LinearSchedule(1000, 1e-4, 0.02);
  EXPECT_EQ(schedule.name, "linear");
  ASSERT_EQ(schedule.num_timesteps(), 1000);
  long double product = 1.0L;
  for (int t = 0; t < 1000; ++t) {
    product *= 1.0L - (1e-4L + (0.02L - 1e-4L) * t / 999.0L);
    EXPECT_NEAR(schedule.alphas_cumprod[t], double(product), 1e-12 * double(product)) << t;
  }
  // log abar_T ~ -sum(beta) - sum(beta^2)/2 = -10.05 - 0.067: DDPM's well-known 4.04e-5.
  EXPECT_NEAR(schedule.alphas_cumprod[999], 4.036e-5, 0.005e-5);
  EXPECT_NEAR(schedule.alphas_cumprod[0], 1.0 - 1e-4, 1e-15);
}

TEST(NoiseScheduleTest, CoefficientsAndWeight) {
  const NoiseSchedule schedule = CosineSchedule(1000);
  for (int t : {0, 20, 500, 980, 999}) {
    const double a = schedule.SqrtAlpha(t), b = schedule.SqrtSigma(t);
    EXPECT_NEAR(a * a + b * b, 1.0, 1e-14);
    EXPECT_NEAR(a * a, schedule.alphas_cumprod[t], 1e-14);
    EXPECT_DOUBLE_EQ(schedule.Weight(t), 1.0 - schedule.alphas_cumprod[t]);
  }
}

TEST(NoiseScheduleTest, AddNoiseIsTheForwardProcess) {
  const NoiseSchedule schedule = CosineSchedule(1000);
  const std::vector<float> x = {-1.f, 0.f, 0.5f, 1.f};
  const std::vector<float> eps = {0.3f, -1.2f, 2.f, 0.f};
  std::vector<float> z(4);
  AddNoise(schedule, 400, x.data(), eps.data(), z.data(), 4);
  const double abar = schedule.alphas_cumprod[400];
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(z[i], std::sqrt(abar) * x[i] + std::sqrt(1 - abar) * eps[i], 1e-6);
  }
}

TEST(NoiseScheduleTest, MakeScheduleByName) {
  absl::StatusOr<NoiseSchedule> cosine = MakeSchedule("cosine");
  ASSERT_TRUE(cosine.ok()) << cosine.status();
  EXPECT_EQ(cosine->alphas_cumprod, CosineSchedule(1000).alphas_cumprod);
  absl::StatusOr<NoiseSchedule> alias = MakeSchedule("squaredcos_cap_v2", 50);
  ASSERT_TRUE(alias.ok()) << alias.status();
  EXPECT_EQ(alias->name, "cosine");
  EXPECT_EQ(alias->num_timesteps(), 50);
  absl::StatusOr<NoiseSchedule> linear = MakeSchedule("linear", 1000);
  ASSERT_TRUE(linear.ok()) << linear.status();
  EXPECT_EQ(linear->alphas_cumprod, LinearSchedule().alphas_cumprod);
}

TEST(NoiseScheduleTest, MakeScheduleRejectsBadInput) {
  absl::StatusOr<NoiseSchedule> unknown = MakeSchedule("sigmoid");
  EXPECT_EQ(unknown.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(unknown.status().message(), HasSubstr("'sigmoid'"));
  EXPECT_THAT(unknown.status().message(), HasSubstr("cosine"));
  absl::StatusOr<NoiseSchedule> empty = MakeSchedule("cosine", 0);
  EXPECT_EQ(empty.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(empty.status().message(), HasSubstr("num_timesteps"));
}

}  // namespace
}  // namespace pb
