# Task descriptions, following DexTOG's (action, part, affordance) scheme. The paper had ChatGPT
# write the conjunction words; these were written here. {action}, {part}, {affordance} are slots;
# task-agnostic descriptions use the templates without {affordance}.
#
# "train" entries are what DexDiffu is trained on; "heldout" entries never appear in training
# and measure generalisation to new wording (new templates, new phrasings of actions, parts and
# affordances).
format: dextog-templates
version: 1

templates:
  train:
    - "please {action} the {part} so that you can {affordance}"
    - "{action} the {part} to {affordance}"
    - "i want to {affordance}, so {action} the {part}"
    - "{action} the {part} in a way that lets you {affordance}"
    - "could you {action} the {part}? i need to {affordance}"
    - "to {affordance}, {action} the {part}"
    - "{action} it by the {part} so you are ready to {affordance}"
    - "get ready to {affordance}: {action} the {part}"
    - "{action} the {part}, then {affordance}"
    - "the goal is to {affordance}; {action} the {part} first"
    - "use your hand to {action} the {part} and {affordance}"
    - "{action} the {part} firmly enough to {affordance}"
    - "you should {action} the {part} if you want to {affordance}"
    - "{action} the {part}; the next step is to {affordance}"
    - "help me {affordance} by having you {action} the {part}"
    - "position your fingers to {action} the {part} and {affordance}"
    - "{action} the {part} so that a finger can {affordance}"
    - "in order to {affordance}, please {action} the {part}"
    - "make sure you {action} the {part}, because we will {affordance}"
    - "{action} the {part} with the goal to {affordance}"
    - "i need you to {action} the {part} and then {affordance}"
    - "{action} the {part} the way you would to {affordance}"
    - "prepare to {affordance} and {action} the {part}"
    - "{action} the {part} so it is easy to {affordance}"
  heldout:
    - "the task: {affordance}. start by making the hand {action} the {part}"
    - "would you mind if you {action} the {part}? afterwards {affordance}"
    - "{affordance} is what we are after, {action} the {part} for it"
    - "first {action} the {part}, the plan is to {affordance}"
    - "with the intention to {affordance}, {action} the {part}"
    - "your job is to {action} the {part} so we can {affordance}"

agnostic_templates:
  train:
    - "please {action} the {part}"
    - "{action} the {part}"
    - "could you {action} the {part}?"
    - "{action} the {part} and lift it"
    - "pick it up: {action} the {part}"
    - "{action} the {part} and hold it steady"
    - "use your hand to {action} the {part}"
    - "i need you to {action} the {part}"
  heldout:
    - "the job is simply to {action} the {part}"
    - "go ahead and {action} the {part} off the table"

actions:
  train: [grasp, grab, hold, take, catch, pick up]
  heldout: [clutch, seize, get hold of]

# Parts name where the hand should be; affordances say what comes after (per task).
tasks:
  stapler_click:
    parts:
      train: [stapler, top of the stapler, stapler arm, stapler body]
      heldout: [upper lever of the stapler]
    affordances:
      train: [staple the papers, click the stapler, press the stapler down, push out a staple]
      heldout: [fasten the sheets together]
  spray_press:
    parts:
      train: [spray bottle, pump head of the sprayer, bottle neck, sprayer]
      heldout: [mist pump]
    affordances:
      train: [press the pump, spray the mist, push the nozzle down, spray some perfume]
      heldout: [release a puff of spray]
  spray_trigger:
    parts:
      train: [trigger sprayer, trigger of the spray bottle, spray bottle, sprayer head]
      heldout: [squeeze handle of the cleaner]
    affordances:
      train: [pull the trigger, spray the cleaner, squeeze the trigger, spray the plants]
      heldout: [shoot a jet of cleaner]
  cap_twist:
    parts:
      train: [cap, cap of the bottle, bottle top, bottle lid]
      heldout: [screw top]
    affordances:
      train: [open the bottle, twist the cap off, unscrew the lid, drink the water]
      heldout: [loosen the closure]
  pen_press:
    parts:
      train: [pen, ballpoint pen, pen barrel, top of the pen]
      heldout: [clicker end of the pen]
    affordances:
      train: [click the pen, press the button, push out the tip, get ready to write]
      heldout: [extend the refill]
  lift_and_hold:
    parts:
      train: [object, item, thing on the table]
      heldout: [article in front of you]
    affordances:
      train: []
      heldout: []
