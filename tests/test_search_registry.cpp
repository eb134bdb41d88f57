// The spec parser and registry: build/query split with defaults, nested specs as values, whitespace,
// malformed text, unknown names (errors list the valid ones), typed accessors.
#include "tests/search_testing.h"

using namespace posebench::search;

namespace {

std::string error_of(const std::string& spec) {
  try {
    parse_spec(spec);
  } catch (const SearchError& e) {
    return e.what();
  }
  return "";
}

TEST(SearchRegistry, SplitsBuildAndQueryParamsWithDefaults) {
  const ParsedSpec s = parse_spec(" lsh( tables = 4 , probes=2 ) ");
  EXPECT_EQ(s.method, "lsh");
  EXPECT_EQ(s.build, (ParamMap{{"tables", "4"}, {"bits", "12"}, {"w", "auto"}, {"rerank", "0.1"}, {"seed", "1"}}));
  EXPECT_EQ(s.query, (ParamMap{{"probes", "2"}, {"threads", "0"}}));
  const ParsedSpec b = parse_spec("brute");
  EXPECT_TRUE(b.build.empty());
  EXPECT_EQ(b.query, (ParamMap{{"threads", "0"}}));
  EXPECT_EQ(parse_spec("kdtree()").build.at("leaf"), "64");
}

TEST(SearchRegistry, NestedSpecIsOneValue) {
  const ParsedSpec s = parse_spec("decoupled(kj=8,sub=kdtree(leaf=8,pcs=3),combine=vote)");
  EXPECT_EQ(s.build.at("sub"), "kdtree(leaf=8,pcs=3)");
  EXPECT_EQ(s.query.at("kj"), "8");
  EXPECT_EQ(s.query.at("combine"), "vote");
  EXPECT_EQ(parse_spec("paired(groups=0+5;1+7)").build.at("groups"), "0+5;1+7");
}

TEST(SearchRegistry, ErrorsNameTheProblemAndListValidNames) {
  EXPECT_NE(error_of("kdtre").find("valid methods: "), std::string::npos);
  EXPECT_NE(error_of("kdtre").find("kdtree"), std::string::npos);
  EXPECT_NE(error_of("bbd(epsilon=1)").find("valid parameters: leaf=32, pcs=16, eps=0"), std::string::npos)
      << error_of("bbd(epsilon=1)");
  EXPECT_NE(error_of("bbd(eps=1").find("expected ')'"), std::string::npos);
  EXPECT_NE(error_of("bbd(eps)").find("expected name=value"), std::string::npos);
  EXPECT_NE(error_of("bbd(eps=1,eps=2)").find("given twice"), std::string::npos);
  EXPECT_NE(error_of("decoupled(sub=kdtree(leaf=8)))").find("unbalanced"), std::string::npos);
  EXPECT_NE(error_of("decoupled(sub=kdtree(leaf=8)").find("unbalanced"), std::string::npos);
  EXPECT_NE(error_of("(leaf=3)").find("no method name"), std::string::npos);
}

TEST(SearchRegistry, TypedAccessors) {
  const ParamMap p{{"i", "42"}, {"x", "0.25"}, {"bad", "4x"}, {"e", ""}};
  EXPECT_EQ(param_int(p, "i"), 42);
  EXPECT_DOUBLE_EQ(param_double(p, "x"), 0.25);
  EXPECT_THROW(param_int(p, "bad"), SearchError);
  EXPECT_THROW(param_int(p, "x"), SearchError);
  EXPECT_THROW(param_double(p, "bad"), SearchError);
  EXPECT_THROW(param_double(p, "e"), SearchError);
  EXPECT_THROW(param_string(p, "missing"), SearchError);
}

TEST(SearchRegistry, EveryOwnMethodIsRegisteredAndBuildsFromItsDefaults) {
  const auto base = posebench::search::testing::random_matrix(300, 48, 1);
  for (const std::string name : {"brute", "kdtree", "bbd", "lsh", "decoupled", "paired", "vptree", "spilltree"}) {
    const MethodInfo& info = method_info(name);
    EXPECT_EQ(info.library, "posebench");
    EXPECT_FALSE(info.description.empty());
    auto index = make_index(name);
    index->build(base.view());
    EXPECT_NO_THROW(index->make_query_params(parse_spec(name).query)) << name;
    EXPECT_EQ(index->size(), 300);
    EXPECT_EQ(index->dim(), 48);
    EXPECT_EQ(parse_spec(index->spec()).method, name) << "spec() parses back: " << index->spec();
  }
}

TEST(SearchRegistry, TraitsAreConsistent) {
  for (const MethodInfo& m : registered_methods()) {
    SCOPED_TRACE(m.name);
    EXPECT_FALSE(m.traits.examples.empty()) << "every method declares at least one example spec";
    for (const auto& spec : m.traits.examples) EXPECT_EQ(parse_spec(spec).method, m.name) << spec;
    for (const auto& spec : m.traits.timed) EXPECT_EQ(parse_spec(spec).method, m.name) << spec;
    const auto names_param = [&](const std::string& p) {
      return std::any_of(m.params.begin(), m.params.end(), [&](const ParamInfo& i) { return i.name == p; });
    };
    if (m.traits.exact == MethodTraits::Exact::WhenParam) {
      EXPECT_TRUE(names_param(m.traits.exact_param));
    }
    if (m.traits.bound != MethodTraits::Bound::None) {
      EXPECT_TRUE(names_param(m.traits.bound_param));
      EXPECT_FALSE(m.traits.guarantee.empty());
    }
  }
  EXPECT_TRUE(is_exact("bbd(eps=0)"));
  EXPECT_FALSE(is_exact("bbd(eps=0.5)"));
  EXPECT_TRUE(is_exact("brute"));
  EXPECT_FALSE(is_exact("lsh"));
  EXPECT_DOUBLE_EQ(distance_bound(parse_spec("bbd(eps=0.5)")), 1.5);
  EXPECT_EQ(distance_bound(parse_spec("kdtree")), 0.0);
}

}  // namespace

// kdtree's leaf codes: f32 (the default, in the canonical spec) or f16; anything else is refused by name.
TEST(SearchRegistry, KdtreeCodesAreF32OrF16) {
  EXPECT_EQ(parse_spec("kdtree").build.at("codes"), "f32");
  EXPECT_NE(make_index("kdtree(codes=f16)")->spec().find("codes=f16"), std::string::npos);
  try {
    make_index("kdtree(codes=f8)");
    ADD_FAILURE() << "codes=f8 was accepted";
  } catch (const SearchError& e) {
    EXPECT_NE(std::string(e.what()).find("codes must be 'f32' or 'f16', got 'f8'"), std::string::npos) << e.what();
  }
}
