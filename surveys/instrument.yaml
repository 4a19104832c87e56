# The post-condition questionnaire (SPEC §6). Edit this file to change the instrument; the code
# reads it through `surveys.load_instrument()` and rejects a malformed file with a message naming it.
#
# Every Likert item is answered on the 7-point scale below. `reverse: true` marks a negatively
# worded item: it is stored as given and scored as 8 - x. Each scale needs at least one positively
# and one negatively worded item. Item ids are stored in the database: never reuse an id for a
# different wording.
#
# `{agent}` in an item's text is what the participant teaches, filled in per study domain by the
# app (the robot studies: "robot", the driving studies: "car"; `study.domain`), so the car study's
# items speak of the car; the stored item id is the same. Placeholders are {lowercase_words} only.
version: 1

anchors:
  1: Strongly disagree
  2: Disagree
  3: Somewhat disagree
  4: Neither agree nor disagree
  5: Somewhat agree
  6: Agree
  7: Strongly agree

scales:
  easy:
    label: Easy
    items:
      - id: easy_pos_1
        text: It was easy to get the {agent} to do what I wanted with this interface.
      - id: easy_pos_2
        text: Using this interface took little effort.
      - id: easy_neg_1
        text: I had to work hard to get the behaviour I wanted with this interface.
        reverse: true
      - id: easy_neg_2
        text: This interface was frustrating to use.
        reverse: true
  intuitive:
    label: Intuitive
    items:
      - id: intuitive_pos_1
        text: I quickly understood how this interface changes the {agent}'s behaviour.
      - id: intuitive_pos_2
        text: The way this interface worked made sense to me.
      - id: intuitive_neg_1
        text: I was often surprised by what the {agent} did after I used this interface.
        reverse: true
      - id: intuitive_neg_2
        text: I could not tell how my inputs to this interface affected the {agent}.
        reverse: true
  accurate:
    label: Accurate
    items:
      - id: accurate_pos_1
        text: With this interface the {agent} ended up behaving the way I wanted.
      - id: accurate_pos_2
        text: This interface let me match the target behaviour closely.
      - id: accurate_neg_1
        text: The {agent}'s final behaviour was far from what I was aiming for.
        reverse: true
      - id: accurate_neg_2
        text: With this interface I had to settle for behaviour that was not quite right.
        reverse: true
  easy_without_visuals:
    label: Easy without visuals
    items:
      - id: novisual_pos_1
        text: I could choose the {agent}'s behaviour with this interface even without seeing it first.
      - id: novisual_pos_2
        text: Once I knew this interface, I could predict what the {agent} would do before it moved.
      - id: novisual_neg_1
        text: Without watching the {agent} move, I would not know what to choose in this interface.
        reverse: true
      - id: novisual_neg_2
        text: I relied on trial and error to see what the {agent} would do with this interface.
        reverse: true
  prefer:
    label: Prefer
    items:
      - id: prefer_pos_1
        text: I would like to use this interface again to teach the {agent}.
      - id: prefer_pos_2
        text: I would recommend this interface to a friend who has a {agent}.
      - id: prefer_neg_1
        text: I would rather not use this interface again.
        reverse: true
      - id: prefer_neg_2
        text: If I had to teach the {agent} again, I would avoid this interface.
        reverse: true
  learn:
    label: Learn
    items:
      - id: learn_pos_1
        text: I needed fewer tries with this interface as I gained experience.
      - id: learn_pos_2
        text: I got better at using this interface the more I used it.
      - id: learn_neg_1
        text: Using this interface more did not make it any easier for me.
        reverse: true
      - id: learn_neg_2
        text: Even after practice I still needed many tries with this interface.
        reverse: true

# Which scales each study asks after each method (same items for every method of the study).
studies:
  robot:
    scales: [easy, intuitive, accurate, easy_without_visuals, prefer]
  driving:
    scales: [easy, intuitive, accurate, easy_without_visuals, prefer, learn]
  followup:
    scales: [easy, intuitive, accurate, easy_without_visuals, prefer, learn]

# Free-text questions asked after each method (optional answers).
open_questions:
  - id: liked
    text: What did you like about this interface?
  - id: disliked
    text: What did you dislike about this interface, or what would you change?

# Asked once at the end of the session; the choices are the study's methods. Stored in
# open_answers with method = final, question_id = preferred_method, text = the chosen method id.
final_question:
  id: preferred_method
  text: Overall, which interface did you prefer?

# Free text asked once at the end (method = final in open_answers). The app asks it on the final
# page (study/app/pages_fixed.py, stored by SessionEngine.submit_final under this id).
final_open_questions:
  - id: comments
    text: Any other comments?
