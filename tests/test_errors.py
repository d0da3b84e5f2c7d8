"""The shared did-you-mean hint of error messages."""

from mjembodied.errors import did_you_mean


def test_did_you_mean_names_the_closest_choices_or_nothing():
    assert did_you_mean("bedrom", ["bedroom", "kitchen", "bathroom"]) == "did you mean 'bedroom'?"
    assert did_you_mean("bed", ["bedroom", "bd", "bet"], cutoff=0.5) == "did you mean 'bd', 'bet', 'bedroom'?"  # at most 3, closest first
    assert did_you_mean("zzz", ["bedroom", "kitchen"]) == ""
    assert did_you_mean(7, [17, "x"], cutoff=0.3) == "did you mean '17'?"  # non-strings compare as text
