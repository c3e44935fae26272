"""``language_stats`` counts words, repeated words and trigrams with the lower-case-words tokenizer, and the
command line samples at equal size and refuses a sample larger than the file."""

from __future__ import annotations

import json

import pytest

from etp_rl.data.language_stats import language_stats, main


def test_known_counts():
    s = language_stats(["Walk past the sofa.", "walk past the red sofa, then stop"])
    assert s["instructions"] == 2
    assert s["distinct_words"] == 7 and s["words_seen_twice"] == 4  # walk past the sofa twice; red then stop once
    assert s["words_seen_5_times"] == 0
    # trigrams: walk past the / past the sofa (shared) + past the red / the red sofa / red sofa then / sofa then stop
    assert s["distinct_trigrams"] == 6 and s["trigrams_per_instruction"] == 3.0
    assert (s["words_mean"], s["share_20_35_words"]) == (5.5, 0.0)


def test_sample_is_seeded_and_checked(tmp_path, capsys):
    f = tmp_path / "r2r.json"
    f.write_text(json.dumps([{"instructions": [f"go to room {chr(97 + i)}"]} for i in range(10)]))
    main(["--sample", "4", "--seed", "1", str(f)])
    main(["--sample", "4", "--seed", "1", str(f)])
    a, b = (json.loads(line) for line in capsys.readouterr().out.splitlines())
    assert a == b and a["instructions"] == 4 and a["distinct_words"] == 3 + 4
    with pytest.raises(SystemExit):
        main(["--sample", "11", str(f)])
    assert "holds only 10 instructions" in capsys.readouterr().err


def test_goal_room_named_reads_r2r_room_words():
    from etp_rl.data.language_stats import goal_room_named

    pairs = [("Walk into the washroom and stop.", "bathroom"),  # an R2R synonym names the room
             ("Walk into room. That's where you'll stop.", "bathroom"),  # no room word
             ("Leave the kitchen and wait in the bedroom.", "bedroom"),
             ("Leave the bedroom and wait in the kitchen.", "dining room")]  # names rooms, not the goal
    assert goal_room_named(pairs) == 0.5
    assert goal_room_named([]) == 0.0
