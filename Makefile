# The two quick-start commands are `make bench` and `make test`; both install what is missing first.
BUILD   ?= build/release
PRESET  ?= release
PY      := .venv/bin/python
RESULTS ?= results/default
CONFIG  ?= bench/configs/default.json

.PHONY: deps build bench pushes motion-matching scaling scaling-large streams transitions-full transitions-budget transitions-seeds transitions-ladder transitions-load transitions-ragdoll hard test test-asan gate fuzz clean

deps:
	@bash .ci/install-deps.sh

build: deps
	cmake --preset $(PRESET) >/dev/null
	cmake --build --preset $(PRESET) -j2

# Main job: the default benchmark on real data, ending in the generated report.
bench: build
	./$(BUILD)/posebench run --config $(CONFIG) --out $(RESULTS)
	./$(BUILD)/posebench transitions --config bench/configs/transitions.json --out $(RESULTS)/transitions
	./$(BUILD)/posebench run --config bench/configs/simulated.json --out $(RESULTS)
	$(PY) -m reports $(RESULTS) --out reports/out
	@echo "report: reports/out/index.html"

# Motion matching as a second workload: Holden's 27 feature columns on Bandai at 60 Hz, our exact methods
# against Holden's box-pruned search (mm-aabb) and Unreal's PCA KNN (ue-pcaknn); docs/benchmarks.md.
motion-matching: build
	./$(BUILD)/posebench run --config bench/configs/motion-matching.json --out results/motion-matching
	$(PY) -m reports $(RESULTS) results/motion-matching --out reports/out

# The scaling sweep (10k .. 1M frames of `all`); not part of `bench`, which must fit in 15 minutes.
scaling: build
	./$(BUILD)/posebench run --config bench/configs/scaling.json --out results/scaling
	$(PY) -m reports $(RESULTS) results/scaling --out reports/out

# The largest sizes real data allows: `all` at 120 Hz (1.41M rows) and with mirrored copies (2.82M), then the same
# without Bandai's elderly clips with them as a cross query set (to 2.41M); about an hour on 2 cores; never part
# of `bench`, `scaling` or `test`. --resume picks up a killed sweep.
scaling-large: build
	./$(BUILD)/posebench run --config bench/configs/scaling-large.json --resume --out results/scaling-large
	./$(BUILD)/posebench run --config bench/configs/scaling-large-cross.json --resume --out results/scaling-large-cross
	$(PY) -m reports $(RESULTS) results/scaling-large results/scaling-large-cross --out reports/out

# Streams (docs/streams.md): warm-started exact search of 30/60/120 Hz Bandai streams, and of the ragdoll's
# own simulated pose streams over the DeepMimic database, vs cold kdtree.
streams: build
	./$(BUILD)/posebench transitions --config bench/configs/transitions.json --methods brute --resume --out results/streams/transitions
	./$(BUILD)/posebench run --config bench/configs/streams.json --out results/streams
	./$(BUILD)/posebench run --config bench/configs/streams-ragdoll.json --out results/streams-ragdoll
	$(PY) -m reports $(RESULTS) results/streams results/streams-ragdoll --out reports/out

# The full transitions sweep (not part of `bench`): the rank ladder r = 1, 2, 5, 10, 50 beside the
# default methods, with docking off and on, and the keyframe sweep (databases reduced at τ = 0.05, 0.1, 0.2 m);
# --resume picks up a killed run. Report from the docking-off run.
transitions-full: build
	./$(BUILD)/posebench transitions --config bench/configs/transitions-full.json --resume --out results/transitions-full/nodock/transitions
	./$(BUILD)/posebench transitions --config bench/configs/transitions-full.json --docking --resume --out results/transitions-full/dock/transitions
	for tau in 0.05 0.1 0.2; do ./$(BUILD)/posebench transitions --config bench/configs/transitions.json \
	  --methods "brute,kdtree,rank(r=10)" --keyframe-tau $$tau --traces 0 --resume \
	  --out results/transitions-full/tau$$tau/transitions || exit 1; done
	$(PY) -m reports results/transitions-full/nodock results/transitions-full/tau0.05 results/transitions-full/tau0.1 \
	  results/transitions-full/tau0.2 --out reports/out-transitions-full

# What the external-force budget buys: exact search (brute, kdtree) at B = 0, 0.1, 0.25, 0.5, 1 × body weight,
# docking off and on, 200 scenarios each, and a report that draws success, falls and the external figures
# against B (docs/transitions.md); brute decides the hand-off for both (--handoff shared: the question is the
# external help, not the method); about 6 minutes on 2 cores; --resume picks up a killed run.
BUDGETS ?= 0 0.1 0.25 0.5 1
transitions-budget: build
	for b in $(BUDGETS); do for d in "" --docking; do ./$(BUILD)/posebench transitions --config bench/configs/transitions.json \
	  --methods brute,kdtree --handoff shared --external-budget $$b $$d --traces 0 --resume \
	  --out results/transitions-budget/b$$b$$d/transitions || exit 1; done; done
	$(PY) -m reports $(foreach b,$(BUDGETS),results/transitions-budget/b$(b) results/transitions-budget/b$(b)--docking) \
	  --out reports/out-transitions-budget

# Does the ranking of methods survive a new draw of scenarios? The default transitions run (five methods,
# 200 scenarios, no docking) for seeds 1..10, and a report of success per seed, each method's rank and tier
# against brute per seed, and the failure gap pooled over the distinct scenarios (docs/transitions.md);
# about 5 minutes on 2 cores; --resume picks up a killed run.
SEEDS ?= 1 2 3 4 5 6 7 8 9 10
transitions-seeds: build
	for s in $(SEEDS); do ./$(BUILD)/posebench transitions --config bench/configs/transitions.json --seed $$s \
	  --traces 0 --resume --out results/transitions-seeds/seed$$s/transitions || exit 1; done
	$(PY) -m reports $(foreach s,$(SEEDS),results/transitions-seeds/seed$(s)) --out reports/out-transitions-seeds

# Transitions over a 400k-row database (docs/transitions.md, "Over a bigger database"):
# the default run on deepmimic, on ragdoll-all (DeepMimic + CMU + Bandai-2 retargeted onto the character), and on
# ragdoll-all with the velocity re-rank (W = 0.2 s, chosen on seed 17; the re-ranked run charges the plain run's
# measured latencies, so the pair differs only in the re-rank), one reporting seed; a few minutes on 2 cores once ragdoll-all is cached.
RAGDOLL_SEED ?= 1011
RERANK_W ?= 0.2
transitions-ragdoll: build
	./$(BUILD)/posebench transitions --config bench/configs/transitions.json --seed $(RAGDOLL_SEED) --resume \
	  --out results/transitions-ragdoll/deepmimic/transitions
	./$(BUILD)/posebench transitions --config bench/configs/transitions-ragdoll.json --seed $(RAGDOLL_SEED) --resume \
	  --out results/transitions-ragdoll/ragdoll-all/transitions
	./$(BUILD)/posebench transitions --config bench/configs/transitions-ragdoll.json --seed $(RAGDOLL_SEED) --resume \
	  --rerank-velocity $(RERANK_W) --latency-file results/transitions-ragdoll/ragdoll-all/transitions/latency.json \
	  --out results/transitions-ragdoll/ragdoll-all-rerank/transitions
	$(PY) -m reports results/transitions-ragdoll/ragdoll-all results/transitions-ragdoll/deepmimic \
	  results/transitions-ragdoll/ragdoll-all-rerank --out reports/out-transitions-ragdoll

# The (1+E) ladder (docs/transitions.md, "The method in the loop"): brute beside ratio(eps=E) for E = 0.05 .. 2,
# each deciding its own hand-off in the loop with no latency charged, 200 scenarios for each of five reporting
# seeds, pooled into the sentence the report opens its transitions section with; about 15 minutes on 2 cores
# (more under load); --resume picks up a killed run.
LADDER_SEEDS ?= 1000 1001 1002 1003 1004
transitions-ladder: build
	for s in $(LADDER_SEEDS); do ./$(BUILD)/posebench transitions --config bench/configs/transitions-ladder.json --seed $$s \
	  --resume --out results/transitions-ladder/seed$$s/transitions || exit 1; done
	$(PY) -m reports.transition_answer $(foreach s,$(LADDER_SEEDS),results/transitions-ladder/seed$(s)) \
	  --out results/transitions-ladder/answer.json
	$(PY) -m reports $(foreach s,$(LADDER_SEEDS),results/transitions-ladder/seed$(s)) --out reports/out-transitions-ladder

# Characters per frame budget: the default methods in the loop with N = 1, 16, 64, 256 characters sharing a
# 1 ms frame, and brute with unlimited time (latency 0) as the reference, for five reporting seeds. Latencies
# are measured once (the first run) and charged to every run after it (--latency-file), so all N see the same
# L. Roughly 40 minutes on 2 cores; --resume picks up a killed run.
LOAD_SEEDS ?= 1000 1001 1002 1003 1004
CHARACTERS ?= 1 16 64 256
LOAD_OUT ?= results/transitions-load
transitions-load: build
	mkdir -p $(LOAD_OUT)
	test -f $(LOAD_OUT)/latency.json || { ./$(BUILD)/posebench transitions --config bench/configs/transitions.json \
	  --seed $(firstword $(LOAD_SEEDS)) --scenarios 1 --traces 0 --out $(LOAD_OUT)/measure/transitions && \
	  cp $(LOAD_OUT)/measure/transitions/latency.json $(LOAD_OUT)/latency.json; }
	for s in $(LOAD_SEEDS); do \
	  ./$(BUILD)/posebench transitions --config bench/configs/transitions.json --seed $$s --methods brute \
	    --latency-us brute=0 --traces 0 --resume --out $(LOAD_OUT)/seed$$s/unlimited/transitions || exit 1; \
	  for n in $(CHARACTERS); do ./$(BUILD)/posebench transitions --config bench/configs/transitions.json --seed $$s \
	    --characters $$n --latency-file $(LOAD_OUT)/latency.json --traces 0 --resume \
	    --out $(LOAD_OUT)/seed$$s/n$$n/transitions || exit 1; done; done
	$(PY) -m reports.transition_answer $(foreach s,$(LOAD_SEEDS),$(LOAD_OUT)/seed$(s)/unlimited \
	  $(foreach n,$(CHARACTERS),$(LOAD_OUT)/seed$(s)/n$(n))) --out $(LOAD_OUT)/answer.json

# The push benchmark (docs/transitions.md, "Stepping"): the chest pushes the balance layer survives standing
# (forward, left, right, backward, 10 perturbed starts each) and walking (12 impact times over the gait cycle,
# by gait phase), capture-point stepping on and off in one run, and the same walks unpushed with the root
# assistance and without it; about 4 minutes on one core. Ends in the report (its "Pushes" section).
pushes: build
	./$(BUILD)/posebench pushes --out results/pushes
	$(PY) -m reports $(wildcard $(RESULTS)) results/pushes --out reports/out

# The hard (cross) query sets on Bandai (docs/benchmarks.md, "Hard query sets"); not part of `bench`, which must
# fit in 15 minutes (this takes about 10 on 2 cores). The gate carries a small cross set of its own.
hard: build
	./$(BUILD)/posebench run --config bench/configs/hard.json --out results/hard
	$(PY) -m reports $(RESULTS) results/hard --out reports/out

# Every test: the C++ suites under CTest, then the report's and the Python module's pytest suites.
test: build
	ctest --preset $(PRESET) -j2
	$(PY) -m pytest -q -n 2 reports/tests --ignore=reports/tests/test_faults.py  # that one ran under ctest (report_faults)
	POSEBENCH_BINARY=$(BUILD)/posebench $(PY) -m pytest -q -p no:cacheprovider python/tests

# The same C++ suites under AddressSanitizer + UndefinedBehaviorSanitizer.
test-asan: deps
	cmake --preset asan >/dev/null
	cmake --build --preset asan -j2
	ctest --preset asan -j2

# The CI performance gate: a small benchmark compared against the committed baseline. A regression (the
# gate's exit 3) is measured and compared once more from scratch: a burst of load can push one figure over
# its tolerance, a real regression fails both times. Any other failure (1: could not compare, 2: usage) is
# final: measuring again cannot fix it (docs/benchmarks.md, docs/cli.md).
GATE_RUN = ./$(BUILD)/posebench run --config bench/configs/gate.json --out results/gate
GATE_CMP = ./$(BUILD)/posebench gate --baseline bench/baselines/gate.json --results results/gate
gate: build
	rm -rf results/gate
	$(GATE_RUN)
	$(GATE_CMP) || { rc=$$?; [ $$rc -eq 3 ] || exit $$rc; \
	  echo "gate: measuring once more; a real regression fails again"; rm -rf results/gate; \
	  $(GATE_RUN) && $(GATE_CMP); }

# libFuzzer (preset `fuzz`: clang, ASan + UBSan): every target in tests/fuzz for FUZZ_SECONDS each,
# one line per target, non-zero exit on any crash. See docs/simd-and-fuzzing.md.
FUZZ_SECONDS ?= 60
fuzz: deps
	cmake --preset fuzz >/dev/null
	cmake --build --preset fuzz -j2
	bash tests/fuzz/run.sh build/fuzz $(FUZZ_SECONDS)

clean:
	rm -rf build
