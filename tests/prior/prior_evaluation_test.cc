// eval-prior: zero-shot caption classification of held-out renders by the committed prior.
#include "prior/prior_evaluation.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "scorer/tiny_prior.h"
#include "scorer/tiny_stage.h"
#include "tests/prior/committed_prior_util.h"

namespace pb {
namespace {

using ::testing::HasSubstr;

std::unique_ptr<CascadeStage> Committed(int stage) {
  RegisterTinyBackend();
  return CreateStage(CommittedStage(stage, 0)).value();  // guidance 0: the conditional prediction
}

TEST(EvalPrior, TheCommittedPriorNamesWhatItSees) {
  auto s1 = Committed(1), s2 = Committed(2);
  PriorEvalOptions o;
  o.renders_per_look = 4;
  o.draws = 4;
  const std::vector<AttributeAccuracy> r = EvaluatePrior(*s1, *s2, o).value();
  ASSERT_EQ(r.size(), 5u);
  const std::pair<const char*, const char*> rows[] = {
      {"texture", "part"}, {"texture", "colour"}, {"texture", "pattern"}, {"localization", "part"}, {"background", "part"}};
  const int candidates[] = {4, 6, 4, 4, 4};
  for (size_t i = 0; i < r.size(); ++i) {
    EXPECT_EQ(r[i].look, rows[i].first);
    EXPECT_EQ(r[i].attribute, rows[i].second);
    EXPECT_EQ(r[i].candidates, candidates[i]);
    EXPECT_EQ(r[i].renders, 4);
    for (int c : r[i].correct) EXPECT_TRUE(c >= 0 && c <= 4);
  }
  // Colours are what this prior knows best (chance: 1 of 6).
  EXPECT_GE(r[1].correct[0], 3) << "stage 1 names the colour";
  EXPECT_GE(r[1].correct[1], 3) << "stage 2 names the colour";
  EXPECT_THAT(PriorEvalTable(r), HasSubstr("| texture | colour | 6 (0.17) | 4 |"));

  // The details account for every decision: each confusion matrix holds every render once per
  // stage with the correct ones on its diagonal, and the per-part counts add up to the same.
  for (const AttributeAccuracy& a : r) {
    ASSERT_EQ(a.labels.size(), size_t(a.candidates)) << a.look << " " << a.attribute;
    ASSERT_EQ(a.by_part.size(), 4u);
    int renders = 0, correct[2] = {0, 0};
    for (const auto& [n, c1, c2] : a.by_part) renders += n, correct[0] += c1, correct[1] += c2;
    EXPECT_EQ(renders, a.renders);
    for (int stage = 0; stage < 2; ++stage) {
      EXPECT_EQ(correct[stage], a.correct[stage]);
      int total = 0, diagonal = 0;
      for (size_t t = 0; t < a.labels.size(); ++t)
        for (size_t n = 0; n < a.labels.size(); ++n) total += a.confusion[stage][t][n], diagonal += t == n ? a.confusion[stage][t][n] : 0;
      EXPECT_EQ(total, a.renders);
      EXPECT_EQ(diagonal, a.correct[stage]);
    }
  }
  EXPECT_EQ(r[2].labels, (std::vector<std::string>{"none", "striped", "dotted", "checkered"}));
  const std::string details = PriorEvalDetails(r);
  EXPECT_THAT(details, HasSubstr("| look | attribute | body | head | legs | tail |"));
  EXPECT_THAT(details, HasSubstr("texture look, pattern, stage 2 (rows: the truth; columns: what it named):\n\n"
                                 "| | none | striped | dotted | checkered |"));
}

TEST(EvalPrior, RefusesStagesThatAreNotACascade) {
  auto s1 = Committed(1), s2 = Committed(2);
  EXPECT_THAT(std::string(EvaluatePrior(*s2, *s1, {}).status().message()),
              HasSubstr("expected stage 1 and a stage 2 over it"));
  PriorEvalOptions none;
  none.renders_per_look = 0;
  EXPECT_FALSE(EvaluatePrior(*s1, *s2, none).ok());
}

}  // namespace
}  // namespace pb
